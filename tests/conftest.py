"""Shared test helpers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import hjspar
from hjspar import tracks
from hjspar.segments import SolveParams
from hjspar.track_solve import make_plan, solve_track
from hjspar.training import TrainConfig, preset

# A small, fast circuit solve: slow top speed (short stopping distance), 1 m cells.
SMALL = SolveParams(
    preset="test", cell_size=1.0, speed_max=16.0, speed_nodes=5, heading_nodes=16, core_length=60.0
)


def tiny_oval_config(agent: str, steps: int, batch_size: int = 64, **fields: object) -> TrainConfig:
    """A preset trained a few hundred steps on the oval in this process (no env worker): 100
    random and warm-up steps, episodes of 150 steps, no evaluation or checkpoint before the end
    (``fields`` override any of them)."""
    defaults: dict[str, object] = dict(
        track="oval",
        steps=steps,
        warmup_steps=100,
        random_steps=100,
        eval_interval=10 * steps,
        eval_max_steps=100,
        log_interval=100,
        checkpoint_interval=10 * steps,
        max_episode_steps=150,
        device="cpu",
        overlap_env_step=False,
        buffer_size=2 * steps,
    )
    config = preset(agent, **(defaults | fields))
    config.sac.batch_size = batch_size
    return config


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def oval() -> hjspar.Track:
    return tracks.load("oval")


@pytest.fixture(scope="session")
def oval_value_file(oval: hjspar.Track, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bundled oval solved at SMALL (a value file), shared by the circuit and shield tests."""
    path = tmp_path_factory.mktemp("oval") / "oval.hjv"
    solve_track(make_plan(oval, SMALL), path, stream=None)
    return path


@pytest.fixture(scope="session")
def oval_value(oval_value_file: Path) -> hjspar.TrackValue:
    return hjspar.load_track_value(oval_value_file)


# A tiny oval solve for hjspar-solve (2 m cells, 5 speeds up to 16 m/s, 8 headings): seconds.
TINY = ["--preset", "coarse", "--speed-max", "16", "--speed-nodes", "5", "--heading-nodes", "8"]
# Without an accel disturbance the braking, and so every segment's grid, is the nominal one.
TINY_DISTURBANCE = "yaw_rate_per_speed=0.03,lateral_velocity_per_speed=0.05"


@pytest.fixture(scope="session")
def tiny_robust_values(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The oval at TINY, nominal and against TINY_DISTURBANCE (value files)."""
    from hjspar.cli import solve as solve_cli

    folder = tmp_path_factory.mktemp("robust")
    oval = str(tracks.bundled("oval"))
    nominal, robust = folder / "nominal.hjv", folder / "robust.hjv"
    assert solve_cli.main([oval, "-o", str(nominal), *TINY]) == 0
    assert solve_cli.main([oval, "-o", str(robust), *TINY, "--disturbance", TINY_DISTURBANCE]) == 0
    return nominal, robust
