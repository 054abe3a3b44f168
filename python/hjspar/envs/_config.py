"""Builds the C++ race and camera configurations from the env's keyword arguments."""

from __future__ import annotations

import math
from typing import Any, Literal

from hjspar._native import core

Mode = Literal["train", "eval"]
DynamicsName = Literal["dynamic", "kinematic"]

# Keyword arguments that map one-to-one onto fields of the C++ RaceConfig (race.hpp documents
# them and holds their defaults; None keeps the default).
TASK_FIELDS = (
    "laps",
    "index_spacing",
    "centreline_bonus",
    "bonus_distance",
    "out_of_bounds_speed_gain",
    "out_of_bounds_penalty_min",
    "out_of_bounds_penalty_max",
    "out_of_bounds_corners",
    "stuck_steps",
    "progress_check_step",
    "min_progress_indices",
    "start_line_probability",
    "spawn_poses",
    "spawn_seed",
    "spawn_speed",
    "track_id",
)


def race_config(
    *,
    mode: Mode,
    dynamics: DynamicsName,
    max_steps: int,
    car_params: Any | None,
    task: dict[str, Any],
) -> Any:
    """A validated ``core.sim.RaceConfig``; raises ValueError naming a bad argument."""
    if mode not in ("train", "eval"):
        raise ValueError(f"mode: expected 'train' or 'eval', got {mode!r}")
    if dynamics not in ("dynamic", "kinematic"):
        raise ValueError(f"dynamics: expected 'dynamic' or 'kinematic', got {dynamics!r}")
    if not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps: expected an integer >= 1, got {max_steps!r}")
    config = core.sim.RaceConfig()
    config.dynamics = dynamics
    config.training = mode == "train"
    config.max_steps = max_steps
    if car_params is not None:
        config.car = car_params
    for name, value in task.items():
        if name not in TASK_FIELDS:
            raise TypeError(f"unexpected argument {name!r}")
        if value is not None:
            try:
                setattr(config, name, value)
            except TypeError as err:
                raise ValueError(f"{name}: {err}") from err
    config.validate()
    return config


def camera_options(width: int, height: int, antialias: bool = True) -> Any:
    """The front camera's options; ``antialias=False`` samples each pixel once (faster)."""
    options = core.sim.CameraOptions()
    if not antialias:
        options.antialias_distance = math.inf
    for name, value in (("camera_width", width), ("camera_height", height)):
        if not isinstance(value, int) or isinstance(value, bool):
            raise ValueError(f"{name}: expected an integer, got {value!r}")
    options.width = width
    options.height = height
    try:
        options.validate()
    except ValueError as err:
        raise ValueError(f"camera size {width}x{height}: {err}") from err
    return options
