"""Solving a whole circuit segment by segment: planning, resumable execution, assembly.

``solve_track`` runs every segment of a plan (``hjspar.segments``) and assembles a
:class:`~hjspar.track_value.TrackValue`. Finished segments are kept in ``OUT.partial/`` (one
atomically written ``.npz`` each, next to a ``plan.json``), so an interrupted solve continues
with the segments still missing; the final file replaces ``OUT`` in one rename and the partial
folder is removed. Segments run on the experiments' runner (``hjspar.experiments.runner``): in
this process (OpenMP over the grid), in worker processes, or as Ray tasks on a cluster; after
Ctrl-C no queued segment starts.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import sys
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

import numpy as np

from hjspar._atomic import atomic_write, check_writable_dir, check_writable_file
from hjspar._native import core
from hjspar._npy import npz_array
from hjspar.experiments import runner
from hjspar.segments import Segment, SolveParams, plan_segments, segment_l
from hjspar.solver import available_memory_bytes, solve
from hjspar.track import Track
from hjspar.track_value import TrackValue

__all__ = ["SolvePlan", "check_memory", "check_output", "make_plan", "solve_track", "parse_size"]

MAX_TIME_STEPS = 1e9  # a solve needing more never ends (also enforced by the bindings' step check)

# Measured cost of one cell-step per thread on this project's 2-core reference machine (see
# bench/), used only for the up-front estimate; the progress line reports the real rate.
_NS_PER_CELL_STEP = {"low": 6.0, "medium": 14.0, "high": 40.0, "very_high": 50.0}
_SWEEPS = {"low": 1, "medium": 2, "high": 3, "very_high": 3}


@dataclasses.dataclass(frozen=True)
class SolvePlan:
    track: Track
    params: SolveParams
    segments: list[Segment]

    @property
    def cells(self) -> int:
        return sum(s.grid.size for s in self.segments)

    def time_step(self) -> float:
        """The CFL-limited step of the finest segment grid (the presets' chord grids share their
        spacings; the release layout sizes each segment's grid to its stretch)."""
        p = self.params
        tan_max = math.tan(max(abs(b) for b in p.steer_bounds))
        rates = []
        for seg in self.segments:
            dx, dy, dv, dpsi = seg.grid.spacing
            rate = p.speed_max / dx + p.speed_max / dy + max(abs(a) for a in p.accel_bounds) / dv
            rate += p.speed_max * tan_max / p.wheelbase / dpsi
            if p.disturbance:  # the disturbance's share of the dissipation, at its largest (top speed)
                (a_lo, a_hi), (y_lo, y_hi), (w_lo, w_hi) = p.dynamics.disturbance_box(p.speed_max)
                rate += max(abs(w_lo), abs(w_hi)) * (1 / dx + 1 / dy)
                rate += max(abs(a_lo), abs(a_hi)) / dv + max(abs(y_lo), abs(y_hi)) / dpsi
            rates.append(rate)
        return p.settings.cfl / max(rates)

    def horizon_seconds(self) -> float:
        """The longest look-back a segment may solve: the horizon, or the convergence limit."""
        return self.params.horizon if self.params.horizon is not None else self.params.max_horizon

    def estimated_seconds(self, threads: int) -> float:
        p = self.params
        horizon = p.horizon if p.horizon is not None else p.speed_max / abs(p.accel_bounds[0]) + 2.5
        steps = horizon / self.time_step()
        ns = _NS_PER_CELL_STEP[p.accuracy]
        return self.cells * steps * ns * 1e-9 / max(1, threads)

    def peak_memory_bytes(self, workers: int) -> int:
        """Solver buffers of the largest segments in flight plus the assembled result."""
        largest = max(s.grid.size for s in self.segments)
        per_worker = core.scratch_bytes(self.segments[0].grid._core, 4, 1) // self.segments[0].grid.size
        per_worker = (per_worker + 3 * 4) * largest  # scratch per cell, plus l, output, copy
        return workers * per_worker + 4 * self.cells

    def describe(self, workers: int, threads: int) -> str:
        p = self.params
        shapes = [s.grid.shape for s in self.segments]
        spacings = np.array([s.grid.spacing for s in self.segments])
        spacing = tuple(round(float(h), 3) for h in spacings.min(axis=0))
        if not np.all(spacings == spacings[0]):
            spacing = f"{spacing} .. {tuple(round(float(h), 3) for h in spacings.max(axis=0))}"
        heading = (
            "periodic" if self.segments[0].grid.periodic[3] else f"track headings +-{p.heading_span:.3g} rad"
        )
        lines = [
            f"track      {self.track.source}: {self.track.length:.0f} m, "
            f"fingerprint {self.track.fingerprint[:12]}",
            f"preset     {p.preset}: "
            + (f"cells {p.cell_size} m, " if p.xy_nodes is None else f"{p.xy_nodes} x, y nodes, ")
            + f"speed 0-{p.speed_max:g} m/s in {p.speed_nodes} nodes, heading {p.heading_nodes} nodes "
            f"({heading}), lookup {p.lookup}, steering +-{p.steer_bounds[1]:.3f} rad, "
            f"scheme {p.accuracy}, " + ("to convergence" if p.horizon is None else f"horizon {p.horizon} s"),
            f"disturbance {p.describe_disturbance()}",
            f"segments   {len(self.segments)} cores of {self.track.length / len(self.segments):.1f} m, "
            f"{p.upstream:g} m upstream and {p.downstream:.1f} m downstream overlap"
            + (" (stopping distance)" if p.overlap is None else ""),
            f"grids      {min(shapes)} .. {max(shapes)} (x, y, v, psi), spacing {spacing}",
            f"cells      {self.cells:,} in all ({self.cells / len(self.segments):,.0f} per segment)",
            f"memory     about {self.peak_memory_bytes(workers) / 2**30:.2f} GiB peak "
            f"with {workers} worker(s)",
            f"time step  {self.time_step() * 1e3:.2f} ms (CFL {p.settings.cfl})",
            f"estimate   about {self.estimated_seconds(threads) / 60:.1f} min on {threads} thread(s)",
        ]
        return "\n".join(lines)


def make_plan(track: Track, params: SolveParams) -> SolvePlan:
    """The segments of a circuit solve; refuses one whose time step could never reach the horizon."""
    plan = SolvePlan(track, params, plan_segments(track, params))
    dt = plan.time_step()
    if not (dt > 0 and plan.horizon_seconds() / dt <= MAX_TIME_STEPS):
        raise ValueError(
            f"the time step comes out at {dt:.3g} s (the CFL limit of the model on these grids): "
            f"{plan.horizon_seconds():g} s of look-back would take more than {MAX_TIME_STEPS:.0e} steps; "
            "check the model options (--wheelbase, --accel-*, --steer-max) and --cell-size"
        )
    return plan


def check_output(out: str | Path) -> None:
    """Refuses an output path (or its ``.partial`` folder) that could not be written, before any
    segment is solved: a directory in its place, a file in the partial folder's, or a folder
    this process cannot write."""
    out = Path(out)
    if out.is_dir():
        raise ValueError(f"{out}: is a directory; the output is a value file, e.g. {out / 'track.hjv'}")
    partial = out.with_name(out.name + ".partial")
    if partial.exists() and not partial.is_dir():
        raise ValueError(f"{partial}: is a file, where the solve keeps its finished segments; move it away")
    check_writable_file(out)
    if partial.is_dir():
        check_writable_dir(partial)


def check_memory(plan: SolvePlan, workers: int, max_memory: int | None = None) -> int:
    """Refuses a plan whose peak memory exceeds ``max_memory`` (default: the memory available
    now, or the cgroup's limit where that is lower); returns the limit used."""
    limit = available_memory_bytes() if max_memory is None else max_memory
    needed = plan.peak_memory_bytes(workers)
    if needed > limit:
        what = "--max-memory" if max_memory is not None else "the memory available now"
        raise ValueError(
            f"the plan needs about {needed / 2**30:.2f} GiB, over {what} ({limit / 2**30:.2f} GiB): "
            "use a coarser preset or --cell-size, or fewer workers"
        )
    return limit


def parse_size(text: str) -> int:
    """'8G', '512M', '2.5GiB', '1000000' -> bytes."""
    units = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}
    t = text.strip().upper().removesuffix("IB").removesuffix("B")
    number, unit = (t[:-1], t[-1]) if t and t[-1] in units else (t, "")
    try:
        value = float(number) * units[unit]
    except ValueError as err:
        raise ValueError(f"--max-memory: cannot read {text!r}; expected e.g. 8G, 512M") from err
    if not value > 0:
        raise ValueError(f"--max-memory must be positive, got {text!r}")
    return int(value)


# --- running one segment (also in worker processes and Ray tasks: plain data in and out) ----


def _solve_segment(
    track_points: np.ndarray,
    source: str,
    params: dict,
    segment: dict,
    threads: int,
    progress: Callable[[float, float], bool] | None = None,
) -> tuple[np.ndarray, dict]:
    if threads > 0:
        core.set_threads(threads)
    track = Track.from_points(track_points, source=source)
    p = SolveParams.from_dict(params)
    seg = Segment.from_dict(segment)
    start = time.perf_counter()
    value = solve(
        p.settings,
        p.dynamics,
        seg.grid,
        segment_l(track, seg),
        horizon=p.horizon,
        progress=progress,
    )
    info = dataclasses.asdict(value.info) | {"seconds": time.perf_counter() - start}
    return value.values, info


class _Progress:
    """One status line per segment on a terminal (a line per finished segment otherwise)."""

    def __init__(self, total: int, estimate: float, stream: TextIO | None) -> None:
        self.total, self.estimate, self.stream = total, estimate, stream
        self.done = 0
        self.start = time.perf_counter()
        self.tty = bool(stream and stream.isatty())

    def _eta(self) -> str:
        elapsed = time.perf_counter() - self.start
        remaining = (
            self.estimate - elapsed if self.done == 0 else elapsed / self.done * (self.total - self.done)
        )
        return time.strftime("%M:%S", time.gmtime(max(0.0, remaining)))

    def step(self, index: int, tau: float, rate: float) -> None:
        if self.stream and self.tty:
            bar = "#" * (20 * self.done // self.total)
            self.stream.write(
                f"\rsegment {index + 1:4d} [{bar:<20}] {self.done}/{self.total}  tau {tau:5.2f} s  "
                f"max|dV/dt| {rate:8.4f}  ETA {self._eta()} "
            )
            self.stream.flush()

    def finished(self, index: int, info: dict, resumed: bool = False) -> None:
        self.done += 1
        if self.stream:
            what = (
                "kept from an earlier run"
                if resumed
                else (f"{info['stop_reason']} at tau {info['final_time']:.2f} s in {info['seconds']:.1f} s")
            )
            prefix = "\r" if self.tty else ""
            self.stream.write(
                f"{prefix}segment {index + 1:4d}/{self.total}: {what}; {self.done}/{self.total} done, "
                f"ETA {self._eta()}\n"
            )
            self.stream.flush()


# --- resumable storage -------------------------------------------------------------------


class _PartialDir:
    def __init__(self, out: Path, plan: SolvePlan) -> None:
        self.path = out.with_name(out.name + ".partial")
        self.plan = plan
        self.description = {
            "track_fingerprint": plan.track.fingerprint,
            "params": plan.params.to_dict(),
            "segments": [s.to_dict() for s in plan.segments],
        }

    def open(self, fresh: bool) -> None:
        plan_file = self.path / "plan.json"
        if fresh and self.path.exists():
            shutil.rmtree(self.path)
        if plan_file.exists():
            stored = json.loads(plan_file.read_text())
            if stored != json.loads(json.dumps(self.description)):
                raise ValueError(
                    f"{self.path}: holds a partial solve of a different track or different settings; "
                    "rerun with --fresh to discard it, or choose another output path"
                )
        else:
            self.path.mkdir(parents=True, exist_ok=True)
            with atomic_write(plan_file, "w") as f:
                json.dump(self.description, f, indent=1)

    def file(self, index: int) -> Path:
        return self.path / f"segment_{index:04d}.npz"

    def load(self, seg: Segment) -> tuple[np.ndarray, dict] | None:
        """A finished segment's values, or None if missing or damaged (then it is redone)."""
        try:
            with open(self.file(seg.index), "rb") as f, np.load(f, allow_pickle=False) as data:
                size = os.fstat(f.fileno()).st_size
                values = npz_array(data, "values", "values", seg.grid.shape, ("float32",), size)
                info = json.loads(str(npz_array(data, "info", "info", shape=(), archive_bytes=size)))
        except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError, json.JSONDecodeError):
            return None
        return (values, info) if isinstance(info, dict) and np.isfinite(values).all() else None

    def store(self, index: int, values: np.ndarray, info: dict) -> None:
        with atomic_write(self.file(index)) as f:
            np.savez(f, values=values, info=np.array(json.dumps(info)))

    def remove(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


# --- the driver ---------------------------------------------------------------------------


def solve_track(
    plan: SolvePlan,
    out: str | Path,
    workers: int = 1,
    ray_address: str | None = None,
    fresh: bool = False,
    max_memory: int | None = None,
    stream: TextIO | None = sys.stderr,
) -> TrackValue:
    """Solves every segment of `plan` (resuming a partial run) and writes the value to `out`.

    Before the first segment it checks that `out` can be written and that the plan's peak memory
    fits `max_memory` (default: the memory available now, or the cgroup limit where lower)."""
    out = Path(out)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    check_output(out)
    check_memory(plan, workers, max_memory)
    partial = _PartialDir(out, plan)
    partial.open(fresh)
    threads = max(1, core.max_threads() // workers) if ray_address is None else 0
    report = _Progress(len(plan.segments), plan.estimated_seconds(core.max_threads()), stream)

    segments = {str(seg.index): seg for seg in plan.segments}
    args = (np.ascontiguousarray(plan.track.points), plan.track.source, plan.params.to_dict())

    def save(job: runner.Job, output: tuple[np.ndarray, dict]) -> tuple[np.ndarray, dict]:
        partial.store(segments[job.id].index, *output)
        return output

    def in_process(job: runner.Job) -> tuple[np.ndarray, dict]:
        """All of this process's threads on the segment, with a live status line."""
        index = segments[job.id].index

        def step(tau: float, rate: float) -> bool:
            report.step(index, tau, rate)
            return True

        return _solve_segment(*args, segments[job.id].to_dict(), 0, step)

    results = runner.run_jobs(
        _solve_segment,
        [runner.Job(key, (*args, seg.to_dict(), threads)) for key, seg in segments.items()],
        load=lambda job: partial.load(segments[job.id]),
        save=save,
        on_done=lambda job, result, reused: report.finished(segments[job.id].index, result[1], reused),
        workers=workers,
        ray_address=ray_address,
        in_process=in_process,
    )
    value = TrackValue(
        plan.track,
        plan.params,
        plan.segments,
        [results[str(s.index)][0] for s in plan.segments],
        [results[str(s.index)][1] for s in plan.segments],
    )
    value.save(out)
    partial.remove()
    return value
