"""Closed-loop checks of a circuit value on the nominal model it was computed for.

With the nominal kinematic car itself as the plant, the HJ safety controller applied whenever
V < margin must keep any policy on the track: the check the issue asks for, and a consistency
test of solver, segment stitching and lookup together.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hjspar import vehicle
from hjspar.track_value import TrackValue

__all__ = ["ShieldedLaps", "shielded_nominal_laps", "random_states_above"]


@dataclasses.dataclass(frozen=True)
class ShieldedLaps:
    runs: int
    left_track: int  # runs in which the car's centre left the drivable area
    completed: int  # runs that covered a full lap of centreline progress
    interventions: float  # fraction of steps on which the safety controller acted
    worst_l: float  # the smallest signed distance to the edge seen in any run
    start_speed: float = math.nan  # mean speed of the starting states, m/s
    mean_speed: float = math.nan  # mean speed over every control period of every run, m/s
    mean_progress: float = math.nan  # centreline metres covered per run, on average
    left_speed: float = math.nan  # median speed of the runs that left, at the step they left, m/s

    @property
    def stayed_on_track(self) -> float:
        return 1.0 - self.left_track / self.runs


def random_states_above(
    value: TrackValue,
    margin: float,
    count: int,
    rng: np.random.Generator,
    speed_max: float | None = None,
) -> np.ndarray:
    """`count` world states on the track with V >= margin: random place, lateral offset, speed
    (uniform up to `speed_max`, default 0.7 of the value's top speed) and heading (within 45
    degrees of the track's direction)."""
    track, params = value.track, value.params
    top = 0.7 * params.speed_max if speed_max is None else speed_max
    chosen: list[np.ndarray] = []
    while sum(len(c) for c in chosen) < count:
        n = 4 * count
        s = rng.uniform(0, track.length, n)
        w = track.widths(s)
        lateral = rng.uniform(-w.right, w.left)
        heading = track.heading(s)
        normal = np.column_stack([-np.sin(heading), np.cos(heading)])
        xy = track.position(s) + normal * lateral[:, None]
        states = np.column_stack(
            [
                xy,
                rng.uniform(0, top, n),
                heading + rng.uniform(-np.pi / 4, np.pi / 4, n),
            ]
        )
        chosen.append(states[value.interpolate(states) >= margin])
    return np.concatenate(chosen)[:count]


def shielded_nominal_laps(
    value: TrackValue,
    margin: float,
    runs: int = 200,
    seed: int = 0,
    max_steps: int = 20_000,
    substeps: int = 5,
    start_speed_max: float | None = None,
    plant_speed_max: float | None = None,
) -> ShieldedLaps:
    """Drives `runs` nominal cars from random states with V >= margin, each for one lap of
    progress (or `max_steps` control periods), with a random policy (L2R's exploration range:
    steer in [-1, 1], accel in [-0.125, 1]) overridden by the optimal safe control whenever
    V < margin. Starting speeds are uniform up to `start_speed_max` (default 0.7 of the value's
    top speed); the plant's speed is capped at `plant_speed_max` (default the value's top speed:
    give two values the same caps to compare them on the same cars)."""
    rng = np.random.default_rng(seed)
    track = value.track
    cap = value.params.speed_max if plant_speed_max is None else plant_speed_max
    dyn = dataclasses.replace(value.params.dynamics, speed_bounds=(0.0, cap))  # no throttle above cap
    dt = vehicle.CONTROL_PERIOD / substeps
    states = random_states_above(value, margin, runs, rng, start_speed_max)
    start_speed = float(states[:, 2].mean())
    speed_sum = 0.0
    left_speeds: list[np.ndarray] = []
    start_s = track.project(states[:, :2]).s
    progress = np.zeros(runs)
    last_s = start_s.copy()
    alive = np.ones(runs, dtype=bool)
    done = np.zeros(runs, dtype=bool)
    left = np.zeros(runs, dtype=bool)
    worst = np.inf
    shield_steps = total_steps = 0
    for _ in range(max_steps):
        active = alive & ~done
        if not active.any():
            break
        idx = np.flatnonzero(active)
        s_now = states[idx]
        v_now, _, safe_u = value.query(s_now)
        u = np.column_stack([rng.uniform(-1, 1, len(s_now)), rng.uniform(-0.125, 1, len(s_now))])
        unsafe = v_now < margin
        u[unsafe] = safe_u[unsafe]
        shield_steps += int(unsafe.sum())
        total_steps += len(s_now)
        controls = vehicle.scale_action(u)[:, ::-1]  # [steer rad, accel] -> the model's [a, delta]
        for _ in range(substeps):  # RK4 with the control held over the period
            k1 = dyn.f(s_now, controls)
            k2 = dyn.f(s_now + 0.5 * dt * k1, controls)
            k3 = dyn.f(s_now + 0.5 * dt * k2, controls)
            k4 = dyn.f(s_now + dt * k3, controls)
            s_now = s_now + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            s_now[:, 2] = np.clip(s_now[:, 2], 0.0, cap)
            l_now = track.signed_distance(s_now[:, :2])
            worst = min(worst, float(l_now.min()))
            leaving = (l_now < 0) & ~left[idx]
            left_speeds.append(s_now[leaving, 2])
            left[idx[l_now < 0]] = True
        speed_sum += float(s_now[:, 2].sum())
        states[idx] = s_now
        s_proj = track.project(s_now[:, :2]).s
        ds = np.mod(s_proj - last_s[idx] + track.length / 2, track.length) - track.length / 2
        progress[idx] += ds
        last_s[idx] = s_proj
        done |= progress >= track.length
        alive &= ~left
    return ShieldedLaps(
        runs=runs,
        left_track=int(left.sum()),
        completed=int(done.sum()),
        interventions=shield_steps / max(1, total_steps),
        worst_l=worst,
        start_speed=start_speed,
        mean_speed=speed_sum / max(1, total_steps),
        mean_progress=float(progress.mean()),
        left_speed=float(np.median(np.concatenate(left_speeds))) if left.any() else math.nan,
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m hjspar.verify VALUE.hjv --margin 2``: the shielded nominal-car check."""
    import argparse

    from hjspar.track_value import load_track_value

    p = argparse.ArgumentParser(prog="python -m hjspar.verify", description=main.__doc__)
    p.add_argument("value", help="a circuit value file written by hjspar-solve")
    p.add_argument("--margin", type=float, default=2.0, help="safety margin eps, metres")
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-steps", type=int, default=20_000, help="control periods (0.1 s) per run")
    p.add_argument(
        "--start-speed-max",
        type=float,
        help="top starting speed, m/s (default: 0.7 of the value's top speed)",
    )
    p.add_argument(
        "--plant-speed-max",
        type=float,
        help="the nominal car's speed cap, m/s (default: the value's top speed)",
    )
    args = p.parse_args(argv)
    result = shielded_nominal_laps(
        load_track_value(args.value),
        args.margin,
        args.runs,
        args.seed,
        args.max_steps,
        start_speed_max=args.start_speed_max,
        plant_speed_max=args.plant_speed_max,
    )
    print(
        f"{result.runs} runs at margin {args.margin} m: stayed on track {100 * result.stayed_on_track:.1f}% "
        f"({result.left_track} left, median speed when leaving {result.left_speed:.1f} m/s), full laps "
        f"{result.completed}, shield active on {100 * result.interventions:.1f}% of steps, closest approach "
        f"to an edge {result.worst_l:.2f} m; mean speed {result.start_speed:.1f} m/s at the start, "
        f"{result.mean_speed:.1f} m/s over the runs, {result.mean_progress:.0f} m of progress per run"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
