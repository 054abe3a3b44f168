"""Closed-loop checks of a circuit value: the shield around a random driver, from random starts.

With the nominal kinematic car itself as the plant (``dynamics="nominal"``), the HJ safety
controller applied whenever V < margin must keep any policy on the track: the check the issue
asks for, and a consistency test of solver, segment stitching and lookup together. With the
simulator's ``dynamic`` car as the plant (``dynamics="dynamic"``: tyre slip, a lagged,
rate-limited steering actuator) it measures what the model gap costs: the check a robust value
(``hjspar-solve --disturbance``) is made to pass.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from hjspar import vehicle
from hjspar._native import core
from hjspar.track_value import TrackValue

__all__ = ["DYNAMICS", "ShieldedLaps", "shielded_laps", "shielded_nominal_laps", "random_states_above"]

DYNAMICS = ("nominal", "dynamic")

# One control period of a batch of cars: (indices of the active runs, their states (n, 4), the
# normalised actions (n, 2)) -> the states after it and the smallest l seen per car during it.
Plant = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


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
    left_speed: float = math.nan  # median speed of the runs that left, after the period they left in, m/s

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
    tried = 0
    while sum(len(c) for c in chosen) < count:
        n = 4 * count
        tried += n
        if tried > 1000 * count:  # V < margin almost everywhere: say so instead of sampling forever
            found = sum(len(c) for c in chosen)
            raise ValueError(
                f"only {found} of {tried:,} random on-track states have V >= {margin:g} m; "
                "the value is too conservative for this margin (try a smaller one)"
            )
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


def _nominal_plant(value: TrackValue, substeps: int, speed_cap: float) -> Plant:
    """The value's own model, RK4 with the control held over the period, l checked per sub-step,
    the speed capped at `speed_cap` (no throttle above it)."""
    track = value.track
    dyn = dataclasses.replace(value.params.dynamics, speed_bounds=(0.0, speed_cap))
    dt = vehicle.CONTROL_PERIOD / substeps

    def step(_: np.ndarray, s_now: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        controls = vehicle.scale_action(u)[:, ::-1]  # [steer rad, accel] -> the model's [a, delta]
        worst = np.full(len(s_now), np.inf)
        for _ in range(substeps):
            k1 = dyn.f(s_now, controls)
            k2 = dyn.f(s_now + 0.5 * dt * k1, controls)
            k3 = dyn.f(s_now + 0.5 * dt * k2, controls)
            k4 = dyn.f(s_now + dt * k3, controls)
            s_now = s_now + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            s_now[:, 2] = np.clip(s_now[:, 2], 0.0, speed_cap)
            worst = np.minimum(worst, track.signed_distance(s_now[:, :2]))
        return s_now, worst

    return step


def _dynamic_plant(value: TrackValue, starts: np.ndarray) -> Plant:
    """The simulator's dynamic car, one per run, placed at its start rolling straight ahead with
    the wheels straight; l is checked once per control period (the simulator's step)."""
    cars = []
    for x, y, v, psi in starts:
        car = core.sim.Car("dynamic")
        car.reset(float(x), float(y), float(psi), float(v))
        cars.append(car)
    track = value.track

    def step(idx: np.ndarray, _: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = np.empty((len(idx), 4))
        for row, (i, (steer, accel)) in enumerate(zip(idx, u.astype(np.float64), strict=True)):
            car = cars[i]
            car.step(float(np.clip(steer, -1, 1)), float(np.clip(accel, -1, 1)))
            st = car.state
            out[row] = (st.x, st.y, st.speed, st.psi)
        return out, track.signed_distance(out[:, :2])

    return step


def shielded_laps(
    value: TrackValue,
    margin: float,
    runs: int = 200,
    seed: int = 0,
    max_steps: int = 20_000,
    dynamics: str = "nominal",
    substeps: int = 5,
    start_speed_max: float | None = None,
    plant_speed_max: float | None = None,
) -> ShieldedLaps:
    """Drives `runs` cars from random states with V >= margin, each for one lap of progress (or
    `max_steps` control periods), with a random policy (L2R's exploration range: steer in
    [-1, 1], accel in [-0.125, 1]) overridden by the optimal safe control whenever V < margin.
    ``dynamics``: "nominal" (the value's own model, RK4 with `substeps` per period) or
    "dynamic" (the simulator's dynamic car). Starting speeds are uniform up to
    `start_speed_max` (default 0.7 of the value's top speed); the nominal car's speed is capped
    at `plant_speed_max` (default the value's top speed: give two values the same caps to
    compare them on the same cars; the dynamic car has its own limits)."""
    if dynamics not in DYNAMICS:
        raise ValueError(f"dynamics: expected one of {', '.join(DYNAMICS)}, got {dynamics!r}")
    rng = np.random.default_rng(seed)
    track = value.track
    cap = value.params.speed_max if plant_speed_max is None else plant_speed_max
    states = random_states_above(value, margin, runs, rng, start_speed_max)
    plant = _nominal_plant(value, substeps, cap) if dynamics == "nominal" else _dynamic_plant(value, states)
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
        s_now, l_min = plant(idx, s_now, u)
        worst = min(worst, float(l_min.min()))
        left_speeds.append(s_now[(l_min < 0) & ~left[idx], 2])
        left[idx[l_min < 0]] = True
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
    """:func:`shielded_laps` on the value's own nominal model."""
    return shielded_laps(
        value, margin, runs, seed, max_steps, "nominal", substeps, start_speed_max, plant_speed_max
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m hjspar.verify VALUE.hjv --margin 2 [--dynamics dynamic]``: the shield around a
    random driver from random starts, on the nominal car (the value's model) or the simulator's
    dynamic car."""
    import argparse
    import sys

    from hjspar.track_value import load_track_value

    p = argparse.ArgumentParser(prog="python -m hjspar.verify", description=main.__doc__)
    p.add_argument("value", help="a circuit value file written by hjspar-solve")
    p.add_argument("--margin", type=float, default=2.0, help="safety margin eps, metres")
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-steps", type=int, default=20_000, help="control periods (0.1 s) per run")
    p.add_argument(
        "--dynamics",
        choices=DYNAMICS,
        default="nominal",
        help="the plant: the value's own nominal model (default) or the simulator's dynamic car",
    )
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
    try:
        if args.runs < 1 or args.max_steps < 1:
            raise ValueError(f"--runs and --max-steps must be >= 1, got {args.runs} and {args.max_steps}")
        value = load_track_value(args.value)
    except ValueError as err:
        print(f"hjspar.verify: error: {err}", file=sys.stderr)
        return 2
    print(f"{value!r}", flush=True)
    result = shielded_laps(
        value,
        args.margin,
        args.runs,
        args.seed,
        args.max_steps,
        args.dynamics,
        start_speed_max=args.start_speed_max,
        plant_speed_max=args.plant_speed_max,
    )
    print(
        f"{args.dynamics} car, {result.runs} runs at margin {args.margin} m: stayed on track "
        f"{100 * result.stayed_on_track:.1f}% ({result.left_track} left, median speed when leaving "
        f"{result.left_speed:.1f} m/s), full laps {result.completed}, shield active on "
        f"{100 * result.interventions:.1f}% of steps, closest approach to an edge {result.worst_l:.2f} m; "
        f"mean speed {result.start_speed:.1f} m/s at the start, {result.mean_speed:.1f} m/s over the "
        f"runs, {result.mean_progress:.0f} m of progress per run"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
