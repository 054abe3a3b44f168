"""Disturbance bounds of the circuit solve's car, as ``hjspar-solve --disturbance`` reads them.

Bounds are given by short names: ``accel`` (m/s^2, an error of v'), ``yaw_rate`` (rad/s, an
error of psi'), ``lateral_velocity`` (m/s, a sideways slip), and the same with ``_per_speed``
(their growth per m/s of speed: 1/s, rad/m and rad; see :class:`~hjspar.dynamics.KinematicCar`).
Each is a magnitude ``b`` (the box [-b, b]) or a pair lo, hi. Either inline,
``accel=0.5,yaw_rate=0.1,lateral_velocity_per_speed=-0.02:0.02``, or a JSON file holding an
object of them, or an object with a ``"disturbance"`` object of them (what
``bench/model_gap.py --bounds-out`` writes, with the figures it fitted them from):
``{"disturbance": {"accel": [-2.0, 1.0], "yaw_rate_per_speed": 0.03}}``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from hjspar.dynamics import KinematicCar

__all__ = ["BOUND_NAMES", "load_disturbance_file", "parse_disturbance", "short_names"]

# short name -> KinematicCar field
BOUND_NAMES: dict[str, str] = {
    field.removesuffix("_disturbance").replace("_disturbance_", "_"): field
    for field in KinematicCar._DISTURBANCES + KinematicCar._PER_SPEED
}


def _box(name: str, value: Any, where: str) -> tuple[float, float]:
    """A magnitude b -> (-b, b); a pair -> (lo, hi); anything else a ValueError naming it."""
    expected = f"{where}: {name}: expected a magnitude b >= 0 or a pair lo, hi with lo <= hi"
    if isinstance(value, bool):
        raise ValueError(f"{expected}, got {value!r}")
    if isinstance(value, (int, float)):
        b = float(value)
        if not (math.isfinite(b) and b >= 0):
            raise ValueError(f"{expected}, got {value!r}")
        return (-b, b) if b else (0.0, 0.0)
    if isinstance(value, (list, tuple)) and len(value) == 2 and not any(isinstance(v, bool) for v in value):
        try:
            lo, hi = float(value[0]), float(value[1])
        except (TypeError, ValueError):
            raise ValueError(f"{expected}, got {value!r}") from None
        if math.isfinite(lo) and math.isfinite(hi) and lo <= hi:
            return lo, hi
    raise ValueError(f"{expected}, got {value!r}")


def _bounds(items: dict[str, Any], where: str) -> dict[str, tuple[float, float]]:
    if not items:
        raise ValueError(f"{where}: no bounds given; known: {', '.join(BOUND_NAMES)}")
    out: dict[str, tuple[float, float]] = {}
    for name, value in items.items():
        if name not in BOUND_NAMES:
            raise ValueError(f"{where}: unknown bound {name!r}; known: {', '.join(BOUND_NAMES)}")
        box = _box(name, value, where)
        if box != (0.0, 0.0):
            out[BOUND_NAMES[name]] = box
    return out


def load_disturbance_file(path: str | os.PathLike[str]) -> dict[str, tuple[float, float]]:
    """The bounds in a JSON file, as ``SolveParams.disturbance`` (KinematicCar field -> box)."""
    try:
        data = json.loads(Path(path).read_text())
    except OSError as err:
        raise ValueError(f"{path}: cannot read it ({err.strerror or err})") from err
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not a JSON file ({err})") from err
    if isinstance(data, dict) and "disturbance" in data:
        data = data["disturbance"]
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object of bounds, got a {type(data).__name__}")
    return _bounds(data, str(path))


def parse_disturbance(text: str) -> dict[str, tuple[float, float]]:
    """``--disturbance``'s argument: a JSON file's path, or inline ``name=b`` / ``name=lo:hi``
    pairs separated by commas."""
    text = text.strip()
    if not text:
        raise ValueError("--disturbance: expected a JSON file or bounds like accel=0.5,yaw_rate=0.1, got ''")
    if "=" not in text:
        return load_disturbance_file(text)
    items: dict[str, Any] = {}
    for part in (p.strip() for p in text.split(",")):
        name, sep, value = (s.strip() for s in part.partition("="))
        if not sep or not name:
            raise ValueError(f"--disturbance: {part!r}: expected name=b or name=lo:hi")
        if name in items:
            raise ValueError(f"--disturbance: {name!r} is given twice")
        try:
            numbers = [float(v) for v in value.split(":")]
        except ValueError:
            raise ValueError(f"--disturbance: {part!r}: {value!r} is not a number or lo:hi") from None
        items[name] = numbers[0] if len(numbers) == 1 else numbers
    return _bounds(items, "--disturbance")


def short_names(disturbance: dict[str, tuple[float, float]]) -> dict[str, list[float]]:
    """``SolveParams.disturbance`` in the short names this module reads (for JSON files)."""
    fields = {field: name for name, field in BOUND_NAMES.items()}
    return {fields[k]: [lo, hi] for k, (lo, hi) in disturbance.items()}
