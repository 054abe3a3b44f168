"""The experiments' one job runner: resumable jobs in this process, a process pool or Ray.

An experiment is a directory of jobs. Each job has an id, unique in its experiment, and the plain
data its work function takes; a finished job leaves a marker (its result file, written
atomically) that a rerun loads instead of running the job again, so an interrupted experiment
resumes where it stopped. Where a marker lies and what it holds is the experiment's: existing
result files are the markers, so stored results stay valid.

One Ctrl-C policy everywhere: the running jobs end on their own (a training run catches its
SIGINT and checkpoints, a short job is abandoned and redone), and no queued job starts. The pool
never queues more jobs than it has processes, so a worker that saw Ctrl-C has nothing queued
to start; no interrupt flag is kept anywhere.

One staleness check: a directory holds one experiment. Its settings are compared with the stored
ones, a setting added after the directory was made reading as its default.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import json
import multiprocessing
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from hjspar._atomic import atomic_write

__all__ = ["Interrupted", "Job", "changed_settings", "check_same_settings", "read_marker", "run_jobs"]


class Interrupted(RuntimeError):
    """A job stopped before its end (Ctrl-C) at a checkpoint; rerunning the experiment resumes it."""


@dataclasses.dataclass(frozen=True)
class Job:
    """One unit of an experiment: ``id`` names it (and its marker), ``args`` is the plain data its
    work function takes (it crosses into worker processes and Ray tasks)."""

    id: str
    args: tuple[Any, ...] = ()


# --- staleness ----------------------------------------------------------------------------------


def changed_settings(
    stored: Mapping[str, Any], current: Mapping[str, Any], defaults: Mapping[str, Any]
) -> list[str]:
    """The settings of ``current`` that ``stored`` has otherwise, a setting missing from ``stored``
    (added after it was written) reading as its entry in ``defaults``."""
    filled = {k: defaults[k] for k in current if k in defaults} | dict(stored)
    return sorted(k for k in current if filled.get(k, _MISSING) != current[k])


_MISSING = object()


def dataclass_defaults(cls: type) -> dict[str, Any]:
    """The fields of a dataclass that have a plain default, with it."""
    return {f.name: f.default for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING}


def check_same_settings(
    path: Path,
    settings: Mapping[str, Any],
    defaults: Mapping[str, Any],
    *,
    upgrade: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
    record: Mapping[str, Any] | None = None,
) -> None:
    """A directory holds one experiment: the first call writes ``settings`` to ``path``; later
    calls refuse other settings (ValueError naming the directory and the settings).

    ``upgrade(stored)``: the stored settings in today's form (a directory written by older
    code). ``record``: written beside the settings on the first call and never compared (where
    the experiment's input files lay, say)."""
    if path.is_file():
        try:
            stored = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ValueError(f"{path}: not readable as the experiment's settings ({err})") from err
        if not isinstance(stored, dict):
            raise ValueError(f"{path}: expected a JSON object of the experiment's settings")
        changed = changed_settings(upgrade(stored) if upgrade else stored, settings, defaults)
        if changed:
            raise ValueError(f"{path.parent}: holds an experiment with other settings ({', '.join(changed)})")
    else:
        with atomic_write(path, "w") as f:
            json.dump(dict(settings) | dict(record or {}), f, indent=1)


# --- markers ------------------------------------------------------------------------------------


def read_marker(path: Path) -> Any | None:
    """A finished job's marker (JSON), or None where there is none or it cannot be read."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def write_marker(path: Path, data: Any) -> None:
    """A finished job's marker, written atomically: a reader sees all of it or none."""
    with atomic_write(path, "w") as f:
        json.dump(data, f, indent=1)


# --- running ------------------------------------------------------------------------------------


def run_jobs(
    work: Callable[..., Any],
    jobs: Sequence[Job],
    *,
    load: Callable[[Job], Any | None],
    save: Callable[[Job, Any], Any],
    on_done: Callable[[Job, Any, bool], None] | None = None,
    workers: int = 1,
    ray_address: str | None = None,
    initializer: Callable[..., None] | None = None,
    initargs: tuple[Any, ...] = (),
    in_process: Callable[[Job], Any] | None = None,
) -> dict[str, Any]:
    """Runs ``work(*job.args)`` for every job that ``load`` finds unfinished and returns every
    job's result by id.

    ``load(job)``: a finished job's result, or None. ``save(job, output)``: writes the job's marker
    and returns its result. ``on_done(job, result, reused)``: progress, the finished jobs first.
    ``workers`` > 1: a spawned process pool (no forked OpenMP or torch thread pools), each process
    set up by ``initializer(*initargs)``; ``ray_address``: one Ray task per job instead.
    ``in_process(job)``: how this process runs a job when it runs them itself (one worker, or one
    job left), where that differs from ``work(*job.args)`` (a live progress line, say).
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    results: dict[str, Any] = {}
    todo = []
    for job in jobs:
        result = load(job)
        if result is None:
            todo.append(job)
        else:
            results[job.id] = result
            if on_done is not None:
                on_done(job, result, True)

    def finish(job: Job, output: Any) -> None:
        results[job.id] = save(job, output)
        if on_done is not None:
            on_done(job, results[job.id], False)

    if ray_address is not None:
        _run_on_ray(ray_address, work, todo, finish)
    elif workers == 1 or len(todo) <= 1:
        for job in todo:
            finish(job, work(*job.args) if in_process is None else in_process(job))
    else:
        _run_in_processes(work, todo, finish, workers, initializer, initargs)
    return results


def _run_in_processes(
    work: Callable[..., Any],
    todo: Sequence[Job],
    finish: Callable[[Job, Any], None],
    workers: int,
    initializer: Callable[..., None] | None,
    initargs: tuple[Any, ...],
) -> None:
    """At most ``workers`` jobs submitted at a time, so that after Ctrl-C or a failed job none is
    queued: the running ones end on their own (their results are kept), then the first error is
    raised."""
    context = multiprocessing.get_context("spawn")
    queue: Iterator[Job] = iter(todo)
    error: BaseException | None = None
    with concurrent.futures.ProcessPoolExecutor(
        min(workers, len(todo)), mp_context=context, initializer=initializer, initargs=initargs
    ) as pool:
        running: dict[concurrent.futures.Future, Job] = {}

        def submit_next() -> None:
            job = next(queue, None) if error is None else None
            if job is not None:
                running[pool.submit(work, *job.args)] = job

        for _ in range(workers):
            submit_next()
        while running:
            try:
                done, _ = concurrent.futures.wait(running, return_when=concurrent.futures.FIRST_COMPLETED)
            except KeyboardInterrupt as err:  # the workers saw the same Ctrl-C
                error = error or err
                continue
            for future in done:
                job = running.pop(future)
                try:
                    output = future.result()
                except BaseException as err:  # noqa: BLE001 - re-raised once the pool is idle
                    error = error or err
                    continue
                finish(job, output)
                submit_next()
    if error is not None:
        raise error


def _run_on_ray(
    address: str, work: Callable[..., Any], todo: Sequence[Job], finish: Callable[[Job, Any], None]
) -> None:
    """One Ray task per job; the experiment's directory must be on storage every node sees."""
    try:
        import ray
    except ImportError as err:
        raise RuntimeError("--ray-address needs Ray: pip install 'hjspar[ray]'") from err
    ray.init(address=address, ignore_reinit_error=True)
    task: Any = ray.remote(num_cpus=1)(work)
    pending = {task.remote(*job.args): job for job in todo}
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                finish(pending.pop(ref), ray.get(ref))
    except BaseException:
        for ref in pending:  # the queued tasks never start
            ray.cancel(ref)
        raise
