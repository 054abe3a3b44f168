"""The experiments' runner: resume, the Ctrl-C policy (no queued job starts), the staleness check."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest

from hjspar.experiments import runner


def _work(folder: str, name: str, seconds: float, fail: bool) -> str:
    """A job that leaves a file when it starts; module-level so that spawned workers import it."""
    (Path(folder) / f"{name}.started").touch()
    time.sleep(seconds)
    if fail:
        raise runner.Interrupted(f"{name}: stopped at a checkpoint")
    return name.upper()


def _store(folder: Path) -> tuple[Any, Any]:
    def load(job: runner.Job) -> Any:
        return runner.read_marker(folder / f"{job.id}.json")

    def save(job: runner.Job, output: Any) -> Any:
        runner.write_marker(folder / f"{job.id}.json", output)
        return output

    return load, save


def _jobs(folder: Path, *specs: tuple[str, float, bool]) -> list[runner.Job]:
    return [runner.Job(name, (str(folder), name, seconds, fail)) for name, seconds, fail in specs]


def test_finished_jobs_are_loaded_not_rerun(tmp_path: Path) -> None:
    load, save = _store(tmp_path)
    jobs = _jobs(tmp_path, ("a", 0, False), ("b", 0, False))
    seen: list[tuple[str, Any, bool]] = []
    first = runner.run_jobs(
        _work, jobs, load=load, save=save, on_done=lambda j, r, u: seen.append((j.id, r, u))
    )
    assert first == {"a": "A", "b": "B"} and json.loads((tmp_path / "a.json").read_text()) == "A"
    for started in tmp_path.glob("*.started"):
        started.unlink()
    again = runner.run_jobs(
        _work, jobs, load=load, save=save, on_done=lambda j, r, u: seen.append((j.id, r, u))
    )
    assert again == first and not list(tmp_path.glob("*.started"))
    assert seen == [("a", "A", False), ("b", "B", False), ("a", "A", True), ("b", "B", True)]


def test_an_interrupted_job_stops_the_queue_in_this_process(tmp_path: Path) -> None:
    load, save = _store(tmp_path)
    jobs = _jobs(tmp_path, ("a", 0, False), ("b", 0, True), ("c", 0, False))
    with pytest.raises(runner.Interrupted, match="b: stopped"):
        runner.run_jobs(_work, jobs, load=load, save=save)
    assert (tmp_path / "a.json").is_file() and not (tmp_path / "c.started").exists()


def test_in_a_pool_no_queued_job_starts_after_an_interruption(tmp_path: Path) -> None:
    """The job running beside the interrupted one ends on its own and is kept; the queued ones
    never start (a pool that had queued them on its workers would start one at once)."""
    load, save = _store(tmp_path)
    jobs = _jobs(tmp_path, ("a", 0, True), ("b", 2.0, False), ("c", 0, False), ("d", 0, False))
    with pytest.raises(runner.Interrupted, match="a: stopped"):
        runner.run_jobs(_work, jobs, load=load, save=save, workers=2)
    assert json.loads((tmp_path / "b.json").read_text()) == "B"
    assert sorted(p.stem for p in tmp_path.glob("*.started")) == ["a", "b"]
    assert runner.run_jobs(_work, jobs[2:], load=load, save=save, workers=2) == {"c": "C", "d": "D"}


def test_a_directory_holds_one_experiment(tmp_path: Path) -> None:
    path = tmp_path / "experiment.json"
    defaults = {"steps": 10, "margin": 3.0}
    runner.check_same_settings(path, {"steps": 5, "margin": 3.0}, defaults)
    runner.check_same_settings(path, {"steps": 5, "margin": 3.0}, defaults)
    with pytest.raises(ValueError, match=f"{tmp_path}: holds an experiment with other settings \\(steps\\)"):
        runner.check_same_settings(path, {"steps": 6, "margin": 3.0}, defaults)
    # a setting added after the directory was made reads as its default
    runner.check_same_settings(path, {"steps": 5, "margin": 3.0, "creep": 2.0}, {**defaults, "creep": 2.0})
    with pytest.raises(ValueError, match="other settings \\(creep\\)"):
        runner.check_same_settings(
            path, {"steps": 5, "margin": 3.0, "creep": 0.0}, {**defaults, "creep": 2.0}
        )
    assert runner.changed_settings({}, {"new": 1}, {}) == ["new"]  # no default: never the same


def test_an_unreadable_settings_file_is_refused_in_one_line(tmp_path: Path) -> None:
    path = tmp_path / "experiment.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match="experiment.json: not readable as the experiment's settings"):
        runner.check_same_settings(path, {"steps": 5}, {})
    path.write_text("[1, 2]")
    with pytest.raises(ValueError, match="experiment.json: expected a JSON object"):
        runner.check_same_settings(path, {"steps": 5}, {})


def test_workers_must_be_positive(tmp_path: Path) -> None:
    load, save = _store(tmp_path)
    with pytest.raises(ValueError, match="workers must be at least 1"):
        runner.run_jobs(_work, [], load=load, save=save, workers=0)
