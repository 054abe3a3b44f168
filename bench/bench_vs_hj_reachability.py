"""hjspar against hj_reachability, side by side on identical problems (issue 2, "Speed").

Each problem is solved by both libraries in one run, each solve in a fresh subprocess of its own
(so its peak resident memory, VmHWM, is that solver's alone), with the same grid, the same
l (computed once here and handed to both), the same scheme (the accuracy preset), global
Lax-Friedrichs dissipation, CFL 0.75, float32, linear extrapolation on the non-periodic axes and
the avoid formulation dV/dtau = min(H, 0) (hj_reachability's backwards_reachable_tube, hjspar's
``avoid="min_hamiltonian"``). hj_reachability's JIT compile is timed apart (a first solve to a
horizon shorter than one step compiles the program; the timed solve reuses it) and excluded.

Run it in the benchmark's environment (bench/setup_env.sh):
    bench/.venv/bin/python bench/bench_vs_hj_reachability.py [--quick] [--only NAME] [--json OUT]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

# The benchmark problems (not the racing car of hjspar.vehicle: this road car brakes at
# 6 m/s^2, as in the figures hj_reachability was first measured with).
DUBINS_SPEED, DUBINS_MAX_TURN_RATE = 1.0, 1.0
CAR_WHEELBASE, CAR_ACCEL_BOUNDS, CAR_STEER_BOUNDS = 3.0, (-6.0, 3.0), (-0.35, 0.35)
ROAD_HALF_WIDTH = 6.0  # m: the drivable road is |y| <= 6
CFL = 0.75
BOUNDARY_MARGIN = 3  # cells: values are compared this far or further from a non-periodic edge
PRESET_SCHEMES = {"low": "first order + RK1", "very_high": "WENO5 + RK3"}


@dataclasses.dataclass(frozen=True)
class Problem:
    """One avoid problem: a model on a grid, l, a look-back horizon and an accuracy preset."""

    name: str
    model: str  # "dubins" | "car4d" | "air3d"
    preset: str  # hj_reachability / hjspar accuracy preset
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    shape: tuple[int, ...]
    periodic_dims: tuple[int, ...]
    horizon: float
    tolerance: float  # the bound on the interior value difference
    # How hj_reachability pads non-periodic axes: "extrapolate" is hjspar's linear extrapolation;
    # hj_reachability's own default, "extrapolate_away_from_zero", differs near the edges.
    hj_boundary: str = "extrapolate"

    @property
    def cells(self) -> int:
        return math.prod(self.shape)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Problem:
        tuples = {k: tuple(v) for k, v in d.items() if isinstance(v, list)}
        return cls(**{**d, **tuples})


def problems(quick: bool) -> list[Problem]:
    """The four problems of issue 2 and Air3D (issue 16); ``quick`` shrinks the grids."""
    dubins_shape = (41, 41, 41) if quick else (101, 101, 101)
    car_shape = (31, 21, 16, 18) if quick else (61, 41, 31, 36)
    air3d_shape = (26, 20, 25) if quick else (51, 40, 50)
    out = []
    for preset in ("low", "very_high"):
        out.append(
            Problem(
                f"dubins_{preset}",
                "dubins",
                preset,
                (-3.0, -3.0, -math.pi),
                (3.0, 3.0, math.pi),
                dubins_shape,
                (2,),
                2.0,
                0.01,
            )
        )
    for preset in ("low", "very_high"):
        out.append(
            Problem(
                f"car4d_{preset}",
                "car4d",
                preset,
                (0.0, -10.0, 0.0, -math.pi),
                (60.0, 10.0, 30.0, math.pi),
                car_shape,
                (3,),
                2.0,
                0.02,
            )
        )
    for preset in ("low", "very_high"):  # hj_reachability's own tutorial problem (its grid, T = 2.8 s)
        out.append(
            Problem(
                f"air3d_{preset}",
                "air3d",
                preset,
                (-6.0, -10.0, 0.0),
                (20.0, 10.0, 2 * math.pi),
                air3d_shape,
                (2,),
                2.8,
                0.02,
            )
        )
    return out


def node_coordinates(p: Problem) -> tuple[np.ndarray, ...]:
    """hjspar's node coordinates (periodic axes exclude hi), to check hj_reachability's against."""
    import hjspar

    return hjspar.Grid(p.lo, p.hi, p.shape, periodic_dims=p.periodic_dims).coordinate_vectors


def failure_margin(p: Problem) -> np.ndarray:
    """l on the grid, in float32: positive where the state is allowed."""
    mesh = np.meshgrid(*node_coordinates(p), indexing="ij")
    if p.model == "dubins":
        margin = np.hypot(mesh[0], mesh[1]) - 1.0  # outside the unit disk
    elif p.model == "air3d":
        margin = np.hypot(mesh[0], mesh[1]) - 5.0  # the pursuer farther than 5 m
    else:
        margin = ROAD_HALF_WIDTH - np.abs(mesh[1])  # on the road
    return margin.astype(np.float32)


def interior_mask(p: Problem) -> np.ndarray:
    """Cells at least BOUNDARY_MARGIN cells from every non-periodic edge."""
    keep = np.ones(p.shape, dtype=bool)
    for k, n in enumerate(p.shape):
        if k in p.periodic_dims:
            continue
        index = [slice(None)] * len(p.shape)
        index[k] = np.r_[0:BOUNDARY_MARGIN, n - BOUNDARY_MARGIN : n]
        keep[tuple(index)] = False
    return keep


# --- workers: each runs in its own process --------------------------------------------------


def _peak_rss_mib() -> float:
    """This process's peak resident memory: VmHWM of its own address space.

    Not ru_maxrss: Linux carries the spawning parent's peak into a child's ru_maxrss across
    fork/vfork + exec, so a child's ru_maxrss reads at least the parent's RSS.
    """
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0  # kB
    raise RuntimeError("no VmHWM in /proc/self/status: peak memory needs Linux")


def _cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def air3d_control_affine() -> Any:
    """hj_reachability's Air3d (speeds 5, turn rates 1) as an hjspar ControlAffine model: the
    evader's turn rate is the control, the pursuer's the disturbance."""
    from hjspar.dynamics import ControlAffine

    def f(s: np.ndarray) -> np.ndarray:
        psi = s[..., 2]
        return np.stack([-5.0 + 5.0 * np.cos(psi), 5.0 * np.sin(psi), 0 * psi], axis=-1)

    def G(s: np.ndarray) -> np.ndarray:
        return np.stack([s[..., 1], -s[..., 0], -np.ones(s.shape[:-1])], axis=-1)[..., None]

    def H(s: np.ndarray) -> np.ndarray:
        return np.array([[0.0], [0.0], [1.0]])

    return ControlAffine(f, G, H, control_bounds=([-1.0], [1.0]), disturbance_bounds=([-1.0], [1.0]))


def _solve_hjspar(p: Problem, margin: np.ndarray) -> dict[str, Any]:
    import hjspar

    grid = hjspar.Grid(p.lo, p.hi, p.shape, periodic_dims=p.periodic_dims)
    if p.model == "dubins":
        dyn: hjspar.dynamics.Dynamics = hjspar.dynamics.DubinsCar(
            speed=DUBINS_SPEED, max_turn_rate=DUBINS_MAX_TURN_RATE
        )
    elif p.model == "air3d":
        dyn = air3d_control_affine()
    else:
        dyn = hjspar.dynamics.KinematicCar(
            wheelbase=CAR_WHEELBASE, accel_bounds=CAR_ACCEL_BOUNDS, steer_bounds=CAR_STEER_BOUNDS
        )
    settings = hjspar.SolverSettings.with_accuracy(
        p.preset, dissipation="global", cfl=CFL, avoid="min_hamiltonian", dtype="float32"
    )
    rss_before = _peak_rss_mib()
    cpu_start, start = _cpu_seconds(), time.perf_counter()
    value = hjspar.solve(settings, dyn, grid, margin, horizon=p.horizon)
    seconds, cpu = time.perf_counter() - start, _cpu_seconds() - cpu_start
    return {
        "values": value.values,
        "solve_s": seconds,
        "cpu_s": cpu,
        "compile_s": 0.0,
        "steps": value.info.steps,
        "time_step": value.info.time_step,
        "rss_before_mib": rss_before,
        "library": f"hjspar {hjspar.__version__} ({Path(hjspar.__file__).parent})",
    }


def _solve_hj_reachability(p: Problem, margin: np.ndarray) -> dict[str, Any]:
    import hj_reachability as hj
    import jax
    import jax.numpy as jnp

    import hj_reachability_models as models

    boundary = tuple(
        hj.boundary_conditions.periodic
        if k in p.periodic_dims
        else getattr(hj.boundary_conditions, p.hj_boundary)
        for k in range(len(p.shape))
    )
    grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(jnp.array(p.lo), jnp.array(p.hi)), p.shape, boundary_conditions=boundary
    )
    if p.model == "dubins":
        dyn: hj.Dynamics = models.DubinsCar(DUBINS_SPEED, DUBINS_MAX_TURN_RATE)
    elif p.model == "air3d":
        dyn = models.Air3d()
    else:
        dyn = models.KinematicCar(CAR_WHEELBASE, CAR_ACCEL_BOUNDS, CAR_STEER_BOUNDS)
    settings = hj.SolverSettings.with_accuracy(
        p.preset,
        artificial_dissipation_scheme=hj.artificial_dissipation.global_lax_friedrichs,
        hamiltonian_postprocessor=hj.solver.backwards_reachable_tube,
        CFL_number=CFL,
    )
    # hj_reachability's own step: CFL / max_x sum_i alpha_i(x) / dx_i, the same bound as hjspar's.
    alpha = hj.utils.multivmap(lambda s: dyn.partial_max_magnitudes(s, 0.0, 0.0, None), np.arange(grid.ndim))(
        grid.states
    )
    time_step = CFL / float(jnp.max(jnp.sum(alpha / jnp.array(grid.spacings), -1)))
    initial = jnp.asarray(margin)
    rss_before = _peak_rss_mib()

    # Time runs backwards in hj_reachability. The first call compiles (and takes one short step).
    start = time.perf_counter()
    hj.solve(
        settings, dyn, grid, jnp.array([0.0, -0.1 * time_step]), initial, progress_bar=False
    ).block_until_ready()
    compile_s = time.perf_counter() - start
    cpu_start, start = _cpu_seconds(), time.perf_counter()
    values = hj.solve(
        settings, dyn, grid, jnp.array([0.0, -p.horizon]), initial, progress_bar=False
    ).block_until_ready()
    seconds, cpu = time.perf_counter() - start, _cpu_seconds() - cpu_start
    return {
        "values": np.asarray(values[-1]),
        "solve_s": seconds,
        "cpu_s": cpu,
        "compile_s": compile_s,
        "steps": math.ceil(p.horizon / time_step - 1e-6),
        "time_step": time_step,
        "rss_before_mib": rss_before,
        "coordinates": [np.asarray(c, dtype=np.float64).tolist() for c in grid.coordinate_vectors],
        "library": f"hj_reachability {hj.__version__}, jax {jax.__version__} on {jax.devices()[0]}",
    }


def run_worker(solver: str, problem_json: str, workdir: Path) -> None:
    p = Problem.from_dict(json.loads(problem_json))
    margin = np.load(workdir / "l.npy")
    solve = _solve_hjspar if solver == "hjspar" else _solve_hj_reachability
    result = solve(p, margin)
    np.save(workdir / f"{solver}_values.npy", result.pop("values"))
    result["peak_rss_mib"] = _peak_rss_mib()
    (workdir / f"{solver}_result.json").write_text(json.dumps(result))


# --- the parent: runs the workers, compares, reports -----------------------------------------


@dataclasses.dataclass
class SolverRun:
    solve_s: float
    cpu_s: float  # user + system CPU time of the solve, over all threads
    compile_s: float
    steps: int
    time_step: float
    peak_rss_mib: float
    rss_before_mib: float
    library: str
    coordinates: list[list[float]] | None = None


def launch(solver: str, p: Problem, workdir: Path, threads: int) -> tuple[SolverRun, np.ndarray]:
    """Runs one solve in a fresh interpreter pinned to ``threads`` CPUs."""
    cpus = sorted(os.sched_getaffinity(0))[:threads]
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "JAX_PLATFORMS": "cpu"}
    env["PYTHONPATH"] = os.pathsep.join(
        [str(Path(__file__).resolve().parent), *filter(None, [os.environ.get("PYTHONPATH")])]
    )
    cmd = [
        sys.executable,
        str(Path(__file__).resolve()),
        "--worker",
        solver,
        "--problem-json",
        json.dumps(dataclasses.asdict(p)),
        "--workdir",
        str(workdir),
        "--cpus",
        ",".join(map(str, cpus)),
    ]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{solver} worker for {p.name} failed (exit {proc.returncode}):\n{proc.stderr}")
    result = json.loads((workdir / f"{solver}_result.json").read_text())
    return SolverRun(**result), np.load(workdir / f"{solver}_values.npy")


@dataclasses.dataclass
class Comparison:
    problem: Problem
    hjspar: SolverRun
    hj: SolverRun
    max_diff_interior: float
    max_diff_all: float
    grid_offset: float  # largest |hj_reachability node - hjspar node| over the axes
    load_before: tuple[float, float, float]  # /proc/loadavg as this problem started

    @property
    def ratio(self) -> float:
        return self.hj.solve_s / self.hjspar.solve_s

    def ns_per_cell_step(self, run: SolverRun) -> float:
        return 1e9 * run.solve_s / (self.problem.cells * run.steps)

    def summary(self) -> dict[str, Any]:
        runs = {}
        for label, r in (("hjspar", self.hjspar), ("hj_reachability", self.hj)):
            runs[label] = {
                "solve_s": r.solve_s,
                "cpu_s": r.cpu_s,
                "jit_compile_s": r.compile_s,
                "steps": r.steps,
                "time_step": r.time_step,
                "ns_per_cell_step": self.ns_per_cell_step(r),
                "cell_steps_per_s": self.problem.cells * r.steps / r.solve_s,
                "peak_rss_mib": r.peak_rss_mib,
                "rss_before_solve_mib": r.rss_before_mib,
                "library": r.library,
            }
        return {
            "problem": dataclasses.asdict(self.problem),
            "cells": self.problem.cells,
            "time_ratio": self.ratio,
            "max_abs_diff_interior": self.max_diff_interior,
            "max_abs_diff_all_cells": self.max_diff_all,
            "grid_offset": self.grid_offset,
            "within_tolerance": self.max_diff_interior <= self.problem.tolerance,
            "load_average_before": self.load_before,
            **runs,
        }


def compare(p: Problem, threads: int) -> Comparison:
    load = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix=f"hjspar_bench_{p.name}_") as tmp:
        workdir = Path(tmp)
        np.save(workdir / "l.npy", failure_margin(p))
        ours, our_values = launch("hjspar", p, workdir, threads)
        theirs, their_values = launch("hj", p, workdir, threads)
    assert theirs.coordinates is not None
    offset = max(
        float(np.max(np.abs(np.asarray(c) - ref)))
        for c, ref in zip(theirs.coordinates, node_coordinates(p), strict=True)
    )
    diff = np.abs(our_values.astype(np.float64) - their_values.astype(np.float64))
    return Comparison(p, ours, theirs, float(diff[interior_mask(p)].max()), float(diff.max()), offset, load)


def _run_line(label: str, c: Comparison, r: SolverRun) -> str:
    cells = c.problem.cells
    line = (
        f"  {label:16s} {r.solve_s:8.2f} s (CPU {r.cpu_s:6.2f} s)  "
        f"{c.ns_per_cell_step(r):7.1f} ns/cell-step  "
        f"{cells * r.steps / r.solve_s:9.3g} cell-steps/s  "
        f"peak RSS {r.peak_rss_mib:5.0f} MiB ({r.rss_before_mib:.0f} up to the solve)"
    )
    return line + (f"; JIT compile {r.compile_s:.2f} s, excluded" if r.compile_s else "")


def report(c: Comparison) -> str:
    p = c.problem
    dims = "x".join(map(str, p.shape))
    verdict = "ok" if c.max_diff_interior <= p.tolerance else "OVER TOLERANCE"
    return "\n".join(
        [
            f"{p.name}: {dims} = {p.cells:,} cells, T = {p.horizon:g} s, "
            f"{PRESET_SCHEMES[p.preset]}, {c.hjspar.steps} time steps "
            f"(hj_reachability: {c.hj.steps}; an RK3 step counts once)",
            _run_line("hjspar", c, c.hjspar),
            _run_line("hj_reachability", c, c.hj),
            f"  ratio {c.ratio:.1f}x   max |V_hjspar - V_hj| {c.max_diff_interior:.2e} on cells "
            f">= {BOUNDARY_MARGIN} from the outer boundary ({verdict}, tolerance "
            f"{p.tolerance:g}), {c.max_diff_all:.2e} on all cells; grid nodes agree to "
            f"{c.grid_offset:.1e}",
        ]
    )


def machine_description(threads: int) -> dict[str, Any]:
    model = "unknown"
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    return {
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "cpu": model,
        "nproc": os.cpu_count(),
        "threads": threads,
        "load_average": os.getloadavg(),
        "python": platform.python_version(),
    }


def write_json(path: Path, machine: dict[str, Any], quick: bool, results: list[Comparison]) -> None:
    from hjspar._atomic import atomic_write

    payload = {
        "machine": {**machine, "load_average_now": os.getloadavg()},
        "quick": quick,
        "results": [c.summary() for c in results],
    }
    with atomic_write(path, "w") as f:
        json.dump(payload, f, indent=2)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smaller grids, for a fast check")
    ap.add_argument(
        "--only",
        action="append",
        metavar="NAME",
        help="run only this problem (car4d_low, ..., or a model: dubins, car4d, air3d); repeatable",
    )
    ap.add_argument(
        "--threads",
        type=int,
        default=len(os.sched_getaffinity(0)),
        help="CPUs for each solver (OpenMP threads for hjspar, CPU affinity for both)",
    )
    ap.add_argument("--json", type=Path, metavar="OUT", help="also write the figures as JSON")
    ap.add_argument(
        "--hj-boundary",
        choices=("extrapolate", "extrapolate_away_from_zero"),
        default="extrapolate",
        help="hj_reachability's padding of non-periodic axes (default: the same as hjspar's)",
    )
    ap.add_argument("--worker", choices=("hjspar", "hj"), help=argparse.SUPPRESS)
    ap.add_argument("--problem-json", help=argparse.SUPPRESS)
    ap.add_argument("--workdir", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--cpus", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if not 1 <= args.threads <= len(os.sched_getaffinity(0)):
        cpus = len(os.sched_getaffinity(0))
        ap.error(f"--threads must lie in [1, {cpus}] (the CPUs this process may use)")
    return args


def select(all_problems: list[Problem], only: list[str] | None) -> list[Problem]:
    if not only:
        return all_problems
    known = {p.name for p in all_problems} | {p.model for p in all_problems}
    unknown = [name for name in only if name not in known]
    if unknown:
        raise SystemExit(f"--only: unknown problem(s) {unknown}; choose from {sorted(known)}")
    return [p for p in all_problems if p.name in only or p.model in only]


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.worker:
        # Pinned before jax or OpenMP start their thread pools, which size themselves from it.
        os.sched_setaffinity(0, {int(c) for c in args.cpus.split(",")})
        run_worker(args.worker, args.problem_json, args.workdir)
        return 0
    chosen = [
        dataclasses.replace(p, hj_boundary=args.hj_boundary) for p in select(problems(args.quick), args.only)
    ]
    machine = machine_description(args.threads)
    load = " ".join(f"{x:.2f}" for x in machine["load_average"])
    print(
        f"{machine['date']}  {machine['cpu']}, nproc {machine['nproc']}, {args.threads} "
        f"thread(s) per solver, load average {load}"
    )
    print(f"hj_reachability pads non-periodic axes with boundary_conditions.{args.hj_boundary}")
    print("peak RSS: VmHWM of each solver's own subprocess (interpreter and imports included)\n")
    results: list[Comparison] = []
    for p in chosen:
        c = compare(p, args.threads)
        print(report(c), flush=True)
        results.append(c)
        if args.json:  # after every problem, so an interrupted run keeps what it measured
            write_json(args.json, machine, args.quick, results)
    print(f"\n{'problem':18s} {'hjspar s':>9s} {'hj s':>9s} {'ratio':>7s} {'max|dV|':>9s} {'tol':>5s}")
    for c in results:
        print(
            f"{c.problem.name:18s} {c.hjspar.solve_s:9.2f} {c.hj.solve_s:9.2f} {c.ratio:6.1f}x "
            f"{c.max_diff_interior:9.2e} {c.problem.tolerance:5g}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
