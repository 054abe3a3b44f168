"""The nominal kinematic model against the dynamic car: open-loop drift, one-step errors, and
disturbance bounds fitted to them.

Drift: a pure-pursuit lap of the track with the dynamic car gives realistic controls and the
true trajectory. From every ``--stride``-th step, a kinematic car starts at the dynamic car's pose
and speed and replays the same controls open loop; the position gap after each horizon is
reported (median, 95th percentile, max), the model error an HJ value computed on the kinematic
car ignores (the paper needed a 4.2 m margin for SafeSAC's value).

One-step errors (``--errors``): for every control period of a driven trajectory, a kinematic car
starts at the dynamic car's (x, y, v, psi) and takes the same action; the differences after the
period, divided by it, are the errors of v' (d_a, m/s^2), of psi' (d_psi, rad/s) and the lateral
velocity (w, m/s: the position error across the start heading) that ``KinematicCar``'s
disturbance stands for. Drivers: ``pure_pursuit`` (laps of the track at two grip budgets),
``random`` (L2R's exploration range, 3 s runs from rest to 40 m/s in open space) and, with
``--value``, ``shielded`` (SafeRandom's lap: random actions inside the HJ shield at ``--margin``;
the closed loop the robust value is for). ``--bounds-out FILE`` writes the fitted bounds (the
JSON ``hjspar-solve --disturbance FILE`` reads); ``--figures DIR`` a plot and a table.

Fit: d_a gets a constant box, [min, max] over speed bins of the bins' quantiles; d_psi and w
grow with speed (a curvature error and a sideslip angle: at rest neither exists, and a constant
lateral velocity would drift a car at rest off the track), each the quantile of d / max(v, 1 m/s)
over the samples. ``--quantile 0.99`` takes the 1st and 99th percentiles; ``--speed-max``
leaves out faster samples (above the value's top speed the lookup calls every state unsafe).

Usage: python bench/model_gap.py [--track thruxton] [--horizons 0.6 1 2 3] [--stride 5] [--out FILE]
       python bench/model_gap.py --errors [--value V.hjv --margin 3.5] [--quantile 0.99]
           [--drivers pure_pursuit random shielded] [--bounds-out FILE] [--figures DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

import hjspar  # noqa: F401  (registers the env ids)
from hjspar import vehicle
from hjspar._atomic import atomic_write
from hjspar._native import core
from hjspar.agents import PurePursuitDriver
from hjspar.agents.base import EXPLORATION_HIGH, EXPLORATION_LOW
from hjspar.agents.random import RandomAgent
from hjspar.disturbance import BOUND_NAMES

SPEED_BINS = (0.0, 2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 45.0, 60.0)
ERROR_NAMES = ("d_a", "d_psi", "w")  # m/s^2, rad/s, m/s
ERROR_UNITS = {"d_a": "m/s^2", "d_psi": "rad/s", "w": "m/s"}
SLOW = 1.0  # m/s: below it the per-speed ratios d / v are taken at this speed
Run = tuple[np.ndarray, np.ndarray]  # true states (N + 1, 4) [x, y, v, psi], actions (N, 2)


def driven_lap(track: str, max_steps: int, **driver: float) -> tuple[np.ndarray, np.ndarray, str]:
    """Controls (N, 2) and true states (N + 1, 4) [x, y, v, psi] of a dynamic-car lap."""
    env = gymnasium.make("hjspar/Racing-v0", track=track, mode="eval", camera_width=16, camera_height=12)
    driver = PurePursuitDriver(env.unwrapped.track, **driver)
    _, info = env.reset(seed=0)
    actions, states = [], [info["state"]]
    for _ in range(max_steps):
        action = driver.act(None, info)
        _, _, terminated, truncated, info = env.step(action)
        actions.append(action)
        states.append(info["state"])
        if terminated or truncated:
            break
    return np.asarray(actions, np.float64), np.asarray(states), info["termination"]


def drift(
    actions: np.ndarray, states: np.ndarray, horizon_steps: int, stride: int
) -> tuple[np.ndarray, np.ndarray]:
    """Position gaps after `horizon_steps` for windows starting every `stride` steps."""
    car = core.sim.Car("kinematic")
    gaps, speeds = [], []
    for start in range(0, len(actions) - horizon_steps, stride):
        x, y, v, psi = states[start]
        car.reset(x, y, psi, v)
        end = car.rollout(actions[start : start + horizon_steps])[-1]
        gaps.append(np.hypot(*(end[:2] - states[start + horizon_steps, :2])))
        speeds.append(v)
    return np.asarray(gaps), np.asarray(speeds)


# --- one-step errors -------------------------------------------------------------------------


def one_step_errors(states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """(N, 4): the speed at the start of each period and the errors d_a, d_psi, w over it."""
    car = core.sim.Car("kinematic")
    dt = vehicle.CONTROL_PERIOD
    rows = np.empty((len(actions), 4))
    for k, (steer, accel) in enumerate(actions):
        x, y, v, psi = states[k]
        car.reset(x, y, psi, v)
        car.step(float(steer), float(accel))
        st = car.state
        gap = states[k + 1, :2] - (st.x, st.y)
        rows[k] = (
            v,
            (states[k + 1, 2] - st.speed) / dt,
            np.remainder(states[k + 1, 3] - st.psi + np.pi, 2 * np.pi) - np.pi,
            -np.sin(psi) * gap[0] + np.cos(psi) * gap[1],
        )
    rows[:, 2:] /= dt
    return rows


def pure_pursuit_runs(track: str, max_steps: int) -> list[Run]:
    """Laps at two grip budgets: gentle (6 m/s^2 in corners) and the driver's default (11)."""
    runs = []
    for lateral_accel in (6.0, 11.0):
        actions, states, outcome = driven_lap(track, max_steps, lateral_accel=lateral_accel)
        print(f"  pure pursuit, {lateral_accel:g} m/s^2 in corners: {len(actions)} steps, {outcome}")
        runs.append((states, actions))
    return runs


def random_runs(seed: int, starts_per_speed: int = 10, steps: int = 30) -> list[Run]:
    """The random driver for `steps` periods from each start speed 0, 2, .., 40 m/s (open space)."""
    rng = np.random.default_rng(seed)
    car = core.sim.Car("dynamic")
    runs = []
    for v0 in np.repeat(np.arange(0.0, 41.0, 2.0), starts_per_speed):
        car.reset(0.0, 0.0, 0.0, float(v0))
        actions = rng.uniform(EXPLORATION_LOW, EXPLORATION_HIGH, (steps, 2))
        states = np.vstack([[0.0, 0.0, v0, 0.0], car.rollout(actions)])
        runs.append((states, actions))
    print(f"  random: {len(runs)} runs of {steps} steps from 0-40 m/s")
    return runs


def shielded_runs(track: str, value_path: str, margin: float, seeds: int, max_steps: int) -> list[Run]:
    """SafeRandom from the start line: the actions the shield applied and the states they led to."""
    from hjspar.experiments.evaluation import blind_env
    from hjspar.track_value import load_track_value
    from hjspar.wrappers.shield import SafetyShield

    value = load_track_value(value_path)
    runs = []
    for seed in range(seeds):
        env = SafetyShield(blind_env(track, "dynamic", max_steps), value, margin)
        agent = RandomAgent(seed)
        obs, info = env.reset(seed=seed)
        states, actions = [info["state"]], []
        while True:
            obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
            states.append(info["state"])
            actions.append(info["applied_action"])
            if terminated or truncated:
                break
        print(f"  shielded (eps {margin:g} m), seed {seed}: {len(actions)} steps, {info['termination']}")
        runs.append((np.asarray(states), np.asarray(actions, np.float64)))
    return runs


def bin_quantiles(errors: np.ndarray, quantile: float) -> list[dict[str, Any]]:
    """Per speed bin: samples, and each error's low and high quantile and its extremes."""
    rows = []
    tail = 100 * (1 - quantile)
    for lo, hi in zip(SPEED_BINS[:-1], SPEED_BINS[1:], strict=True):
        inside = errors[(errors[:, 0] >= lo) & (errors[:, 0] < hi)]
        if len(inside) < 20:
            continue
        row: dict[str, Any] = {"speed": [lo, hi], "samples": len(inside)}
        for k, name in enumerate(ERROR_NAMES, start=1):
            row[name] = [
                float(np.percentile(inside[:, k], tail)),
                float(np.percentile(inside[:, k], 100 - tail)),
            ]
            row[name + "_extremes"] = [float(inside[:, k].min()), float(inside[:, k].max())]
        rows.append(row)
    return rows


def fit_bounds(errors: np.ndarray, quantile: float) -> dict[str, list[float]]:
    """The disturbance bounds (short names, as hjspar-solve --disturbance reads them)."""
    tail = 100 * (1 - quantile)
    rows = bin_quantiles(errors, quantile)
    accel = [min(r["d_a"][0] for r in rows), max(r["d_a"][1] for r in rows)]
    ratio = errors[:, 2:] / np.maximum(errors[:, :1], SLOW)
    bounds = {"accel": accel}
    for k, name in enumerate(("yaw_rate_per_speed", "lateral_velocity_per_speed")):
        bounds[name] = [
            float(np.percentile(ratio[:, k], tail)),
            float(np.percentile(ratio[:, k], 100 - tail)),
        ]
    assert set(bounds) <= set(BOUND_NAMES)
    return {k: [round(lo, 4), round(hi, 4)] for k, (lo, hi) in bounds.items()}


def bound_at(bounds: dict[str, list[float]], name: str, speed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (lo, hi) box of error `name` at each speed."""
    key = {"d_a": "accel", "d_psi": "yaw_rate", "w": "lateral_velocity"}[name]
    lo, hi = bounds.get(key, [0.0, 0.0])
    s_lo, s_hi = bounds.get(key + "_per_speed", [0.0, 0.0])
    return lo + s_lo * speed, hi + s_hi * speed


def errors_table(by_driver: dict[str, np.ndarray], quantile: float) -> str:
    pct = f"p{100 * (1 - quantile):g} .. p{100 * quantile:g}"
    lines = [
        f"| driver | speed (m/s) | samples | d_a (m/s^2) {pct} | d_psi (rad/s) {pct} | w (m/s) {pct} |",
        "|---|---|---|---|---|---|",
    ]
    for driver, errors in by_driver.items():
        for row in bin_quantiles(errors, quantile):
            cells = " | ".join(f"{row[n][0]:.2f} .. {row[n][1]:.2f}" for n in ERROR_NAMES)
            lines.append(
                f"| {driver} | {row['speed'][0]:g}-{row['speed'][1]:g} | {row['samples']} | {cells} |"
            )
    return "\n".join(lines) + "\n"


def plot_errors(by_driver: dict[str, np.ndarray], bounds: dict[str, list[float]], path: Path) -> None:
    """Each error against speed (a sample of the points per driver) with the fitted bounds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hjspar._atomic import atomic_write

    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    rng = np.random.default_rng(0)
    speed = np.linspace(0, max(float(np.max(e[:, 0])) for e in by_driver.values()), 200)
    for k, (ax, name) in enumerate(zip(axes, ERROR_NAMES, strict=True), start=1):
        for driver, errors in by_driver.items():
            shown = errors[rng.permutation(len(errors))[:4000]]
            ax.plot(shown[:, 0], shown[:, k], ".", markersize=2, alpha=0.3, label=driver)
        lo, hi = bound_at(bounds, name, speed)
        ax.plot(speed, lo, "k-", linewidth=1.2, label="fitted bound")
        ax.plot(speed, hi, "k-", linewidth=1.2)
        spread = max(float(np.max(np.abs(hi))), float(np.max(np.abs(lo))))
        ax.set_ylim(-1.5 * spread, 1.5 * spread)
        ax.set_xlabel("speed (m/s)")
        ax.set_ylabel(f"{name} ({ERROR_UNITS[name]})")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, markerscale=4)
    fig.suptitle("One-step errors of the kinematic model against the dynamic car")
    fig.tight_layout()
    with atomic_write(path) as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)


def errors_main(args: argparse.Namespace) -> dict[str, Any]:
    print(f"one-step errors of the kinematic model against the dynamic car on {args.track}:")
    drivers: dict[str, list[Run]] = {}
    if "pure_pursuit" in args.drivers:
        drivers["pure_pursuit"] = pure_pursuit_runs(args.track, args.max_steps)
    if "random" in args.drivers:
        drivers["random"] = random_runs(args.seed)
    if "shielded" in args.drivers:
        if args.value is None:
            raise SystemExit("model_gap.py: error: the shielded driver needs --value (and --margin)")
        drivers["shielded"] = shielded_runs(args.track, args.value, args.margin, args.seeds, args.max_steps)
    by_driver = {name: np.vstack([one_step_errors(*run) for run in runs]) for name, runs in drivers.items()}
    by_driver = {name: errors[errors[:, 0] <= args.speed_max] for name, errors in by_driver.items()}
    table = errors_table(by_driver, args.quantile)
    print(table)
    bounds = fit_bounds(np.vstack(list(by_driver.values())), args.quantile)
    per_driver = {name: fit_bounds(errors, args.quantile) for name, errors in by_driver.items()}
    for name, fitted in per_driver.items():
        print(f"bounds from {name} alone: {fitted}")
    print(f"bounds covering every driver (quantile {args.quantile:g}): {bounds}")
    figures = {
        "disturbance": bounds,
        "quantile": args.quantile,
        "speed_max": args.speed_max,
        "track": args.track,
        "drivers": {name: {"samples": len(e), "bounds": per_driver[name]} for name, e in by_driver.items()},
        "shielded": {"value": args.value, "margin": args.margin} if "shielded" in drivers else None,
        "bins": {name: bin_quantiles(errors, args.quantile) for name, errors in by_driver.items()},
        "command": "python bench/model_gap.py " + " ".join(sys.argv[1:]),
    }
    if args.bounds_out:
        from hjspar._atomic import atomic_write

        with atomic_write(args.bounds_out, "w") as f:
            json.dump(figures, f, indent=1)
    if args.figures:
        from hjspar._atomic import atomic_write

        folder = Path(args.figures)
        folder.mkdir(parents=True, exist_ok=True)
        plot_errors(by_driver, bounds, folder / "one_step_errors.png")
        with atomic_write(folder / "one_step_errors.md", "w") as f:
            f.write(table)
    return figures


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", default="thruxton")
    parser.add_argument("--horizons", type=float, nargs="+", default=[0.3, 0.6, 1.0, 2.0, 3.0])
    parser.add_argument("--stride", type=int, default=5)
    parser.add_argument("--max-steps", type=int, default=5000)
    parser.add_argument("--out", help="also write the figures as JSON here")
    parser.add_argument("--errors", action="store_true", help="one-step errors and fitted bounds instead")
    parser.add_argument(
        "--drivers",
        nargs="+",
        default=["pure_pursuit", "random"],
        choices=["pure_pursuit", "random", "shielded"],
    )
    parser.add_argument("--value", help="the value file the shielded driver's shield uses")
    parser.add_argument("--margin", type=float, default=3.5, help="the shielded driver's eps, metres")
    parser.add_argument("--seeds", type=int, default=3, help="shielded runs (seeds 0..n-1)")
    parser.add_argument("--seed", type=int, default=0, help="the random driver's seed")
    parser.add_argument(
        "--speed-max", type=float, default=60.0, help="fit samples up to this speed (the value's top)"
    )
    parser.add_argument("--quantile", type=float, default=0.99, help="bounds cover this share of each tail")
    parser.add_argument("--bounds-out", help="write the fitted bounds (hjspar-solve --disturbance FILE)")
    parser.add_argument("--figures", help="write one_step_errors.png and .md into this folder")
    args = parser.parse_args(argv)
    if args.errors:
        if not 0.5 < args.quantile <= 1:
            parser.error(f"--quantile: expected a number in (0.5, 1], got {args.quantile}")
        return errors_main(args)

    actions, states, outcome = driven_lap(args.track, args.max_steps)
    mean_speed = float(np.mean(states[:, 2]))
    print(
        f"pure-pursuit lap of {args.track} with the dynamic car: {len(actions)} steps, {outcome}, "
        f"mean speed {mean_speed * 3.6:.1f} km/h"
    )
    print(
        f"{'horizon s':>10} {'windows':>8} {'median m':>9} {'p95 m':>7} {'max m':>7}"
        "  (the paper's margin: 4.2 m)"
    )
    figures: dict[str, Any] = {
        "track": args.track,
        "steps": len(actions),
        "outcome": outcome,
        "horizons": {},
    }
    for horizon in args.horizons:
        steps = max(1, round(horizon / vehicle.CONTROL_PERIOD))
        gaps, _ = drift(actions, states, steps, args.stride)
        row = {
            "windows": len(gaps),
            "median_m": float(np.median(gaps)),
            "p95_m": float(np.percentile(gaps, 95)),
            "max_m": float(np.max(gaps)),
        }
        figures["horizons"][f"{horizon:g}"] = row
        print(
            f"{horizon:10.1f} {row['windows']:8d} {row['median_m']:9.2f} "
            f"{row['p95_m']:7.2f} {row['max_m']:7.2f}"
        )
    if args.out:
        with atomic_write(args.out, "w") as f:
            json.dump(figures, f, indent=2)
    return figures


if __name__ == "__main__":
    main()
