"""A long solve is never wasted: the output, the memory and the model are checked before the
first segment, a time step too small to finish is refused, and Ctrl-C stops ``hjspar.solve``
within a time step even without a progress callback."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import hjspar
from hjspar import track_solve, tracks
from hjspar.cli import solve as solve_cli
from hjspar.segments import PRESETS

OVAL = str(tracks.bundled("oval"))


@pytest.fixture
def no_segment_solved(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fails the test if any segment starts solving."""

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a segment was solved before the refusal")

    monkeypatch.setattr(track_solve, "_solve_segment", refuse)
    monkeypatch.setattr(track_solve, "segment_l", refuse)


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert solve_cli.main(argv) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("hjspar-solve: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_the_output_is_checked_before_the_first_segment(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_segment_solved: None
) -> None:
    coarse = [OVAL, "--preset", "coarse", "-o"]
    (tmp_path / "folder").mkdir()
    assert "folder: is a directory" in _refused([*coarse, str(tmp_path / "folder")], capsys)
    (tmp_path / "file").write_text("")
    assert "cannot write there" in _refused([*coarse, str(tmp_path / "file" / "v.hjv")], capsys)
    (tmp_path / "v.hjv.partial").write_text("")
    assert "v.hjv.partial: is a file" in _refused([*coarse, str(tmp_path / "v.hjv")], capsys)
    with pytest.raises(ValueError, match="is a directory"):
        track_solve.solve_track(track_solve.make_plan(tracks.load("oval"), PRESETS["coarse"]), tmp_path)
    assert not list(tmp_path.rglob("*.probe"))  # the write probes leave nothing


def test_a_plan_over_the_memory_is_refused_before_allocating(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_segment_solved: None
) -> None:
    message = _refused([OVAL, "--cell-size", "0.05", "-o", str(tmp_path / "v.hjv")], capsys)
    assert "over the memory available now" in message
    assert "over --max-memory" in _refused([OVAL, "--max-memory", "1M", "--dry-run"], capsys)
    assert not (tmp_path / "v.hjv.partial").exists()


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        (["--wheelbase", "0"], "wheelbase must be a positive length"),
        (["--wheelbase", "nan"], "wheelbase"),
        (["--wheelbase", "1e-300"], "time step comes out at"),
        (["--horizon", "-1"], "horizon must be a look-back time >= 0"),
        (["--accel-min", "1"], "accel_bounds"),
        (["--accel-max", "inf"], "accel_bounds"),
        (["--steer-max", "2"], "steer_bounds"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_model_and_grid_options_are_validated_up_front(
    options: list[str], expected: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert expected in _refused([OVAL, *options, "--dry-run", "-o", str(tmp_path / "v.hjv")], capsys)


def _car_problem(nodes: int = 9) -> tuple[hjspar.Grid, np.ndarray]:
    grid = hjspar.Grid([-5, -5, 0, -np.pi], [5, 5, 10, np.pi], [nodes, nodes, 5, 8], periodic_dims=[3])
    y = grid.states()[..., 1]
    return grid, (4.0 - np.abs(y)).astype(np.float32)


def test_a_time_step_that_cannot_finish_is_refused() -> None:
    grid, l = _car_problem()
    settings = hjspar.SolverSettings.with_accuracy("low")
    car = hjspar.dynamics.KinematicCar(wheelbase=1e-300)
    with pytest.raises(ValueError, match="time step came out at"):
        hjspar.solve(settings, car, grid, l)
    with pytest.raises(ValueError, match="time step came out at"):
        hjspar.solve(settings, car, grid, l, horizon=[0.0, 1e-12, 2.0])  # after a short horizon
    line = hjspar.Grid([-1, -1], [1, 1], [11, 11])
    with pytest.raises(ValueError, match="time step came out at"):  # a subnormal step
        hjspar.solve(settings, hjspar.dynamics.DoubleIntegrator(1e308), line, np.ones((11, 11)), 1.0)
    assert hjspar.solve(settings, hjspar.dynamics.KinematicCar(), grid, l, horizon=0.5).info.steps > 0


class _Interrupted(Exception):
    pass


def test_ctrl_c_stops_a_solve_without_a_progress_callback() -> None:
    """SIGINT after 0.3 s of a solve that takes tens of seconds: it must end within a few steps."""
    grid = hjspar.Grid([-3, -3, -np.pi], [3, 3, np.pi], [61, 61, 61], periodic_dims=[2])
    x, y, _ = np.moveaxis(grid.states(), -1, 0)
    l = (np.hypot(x, y) - 1.0).astype(np.float32)
    dubins = hjspar.dynamics.DubinsCar(speed=1.0, max_turn_rate=1.0)
    settings = hjspar.SolverSettings.with_accuracy("low")

    def interrupt(signum: int, frame: object) -> None:
        raise _Interrupted

    previous = signal.signal(signal.SIGINT, interrupt)
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    try:
        start = time.perf_counter()
        timer.start()
        with pytest.raises(_Interrupted):
            hjspar.solve(settings, dubins, grid, l, horizon=2000.0)
        elapsed = time.perf_counter() - start
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert elapsed < 3.0, f"the solve ran {elapsed:.1f} s after Ctrl-C"
