"""Splitting a circuit into overlapping segments, each with its own 4D grid in a local frame.

A segment's *core* is the stretch of track [s_begin, s_end) whose states it answers for. Its grid
covers the core plus a short stretch upstream and, downstream, the overlap: the stopping distance
at the grid's top speed, so that every braking manoeuvre that starts in the core stays on the
grid (a shorter overlap makes values near the cut wrong: the test suite shows it). The local
frame is aligned with the chord of the covered stretch; its axes are (x, y) in metres, the speed
v and the heading relative to the frame's +x axis.

Two layouts (``SolveParams.layout``):

- ``"chord"`` (hjspar's presets): the frame is aligned with the chord of the covered stretch, the
  grid covers every edge point of it plus ``lateral_margin`` on both axes at ``cell_size``
  spacing, and the heading axis is the full, periodic circle.
- ``"release"`` (``--preset paper``, the SPAR release's SafeSAC value): the frame sits at the
  centreline point of the core's start, aligned with the track's heading there; x and y span the
  rectangle of the window's four end boundary points (left and right edge at its first and last
  point), y widened by ``lateral_margin``, in a fixed ``xy_nodes`` nodes whatever the size.

With ``heading_span`` set, the heading axis covers only the window's range of track headings
(relative to the frame) widened by +-``heading_span``: a range shorter than 2 pi, so the axis is
*not* periodic. (The release marked such an axis periodic, which wraps the value at one end of
the range onto the other; hjspar does not copy that.)
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np

from hjspar import vehicle
from hjspar.dynamics import KinematicCar
from hjspar.grid import Grid
from hjspar.settings import Accuracy, SolverSettings
from hjspar.track import Track

__all__ = ["PRESETS", "SolveParams", "Segment", "plan_segments", "segment_l", "stopping_distance"]

Preset = Literal["coarse", "default", "fine", "paper"]
LOOKUPS = ("off_grid_unsafe", "clip")
LAYOUTS = ("chord", "release")


@dataclasses.dataclass(frozen=True)
class SolveParams:
    """Everything that determines a circuit solve; recorded in the output file.

    The nominal model is the paper's kinematic car (Eq. 7) with hjspar's shared constants
    (``hjspar.vehicle``): wheelbase 3 m, acceleration [-16, 6] m/s^2, full lock 0.35 rad.
    ``disturbance`` (empty: the nominal car) maps :class:`~hjspar.dynamics.KinematicCar`'s
    disturbance fields (``accel_disturbance``, ``yaw_rate_disturbance_per_speed``, ...) to their
    (lo, hi) bounds: the robust car every segment is solved against (``hjspar.disturbance``).
    """

    preset: str = "custom"
    cell_size: float = 1.0  # metres, x and y of the local grid
    speed_max: float = 60.0  # m/s, the top of the grid's speed axis
    speed_nodes: int = 16
    heading_nodes: int = 24
    core_length: float = 40.0  # target core length in metres (cores split the lap evenly)
    upstream: float = 12.0  # metres of track before the core on the grid (see backward_speed_max)
    overlap: float | None = None  # downstream metres after the core; None: the stopping distance
    lateral_margin: float = 3.0  # metres of grid beyond the track's edges
    accuracy: Accuracy = "low"
    horizon: float | None = None  # look-back seconds; None: solve to convergence
    convergence_tolerance: float = 0.01  # m/s of value change (see SolverSettings)
    convergence_floor: float = -2.0  # metres: nodes deeper in the failure set do not count
    max_horizon: float = 12.0  # seconds; a segment still changing then is reported as such
    wheelbase: float = vehicle.WHEELBASE
    accel_bounds: tuple[float, float] = (vehicle.ACCEL_MIN, vehicle.ACCEL_MAX)
    steer_bounds: tuple[float, float] = (-vehicle.MAX_STEER, vehicle.MAX_STEER)
    layout: str = "chord"  # "chord" or "release" (module docstring)
    xy_nodes: tuple[int, int] | None = None  # fixed x, y node counts per segment; None: cell_size
    heading_span: float | None = None  # None: the full circle (periodic); else track headings +- this
    # What a state off its segment's grid gets at lookup: "off_grid_unsafe" (negative, brake) or
    # "clip" (moved onto the grid's nearest point, as the SPAR release's SafeSAC did).
    lookup: str = "off_grid_unsafe"
    disturbance: dict[str, tuple[float, float]] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        positive = ("cell_size", "speed_max", "core_length", "max_horizon", "convergence_tolerance")
        for name in positive:
            if not (getattr(self, name) > 0 and math.isfinite(getattr(self, name))):
                raise ValueError(f"SolveParams.{name} must be positive, got {getattr(self, name)}")
        for name in ("upstream", "lateral_margin"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"SolveParams.{name} must be >= 0, got {getattr(self, name)}")
        if self.overlap is not None and not self.overlap >= 0:
            raise ValueError(f"SolveParams.overlap must be >= 0, got {self.overlap}")
        if self.speed_nodes < 2 or self.heading_nodes < 4:
            raise ValueError("SolveParams: need at least 2 speed nodes and 4 heading nodes")
        if not (self.wheelbase > 0 and math.isfinite(self.wheelbase)):
            raise ValueError(f"SolveParams.wheelbase must be a positive length (m), got {self.wheelbase}")
        if self.horizon is not None and not (self.horizon >= 0 and math.isfinite(self.horizon)):
            raise ValueError(
                f"SolveParams.horizon must be a look-back time >= 0 s (or None: converge), got {self.horizon}"
            )
        if not math.isfinite(self.convergence_floor):
            raise ValueError(f"SolveParams.convergence_floor must be finite, got {self.convergence_floor}")
        lo, hi = self.accel_bounds
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < 0 <= hi):
            raise ValueError(
                f"SolveParams.accel_bounds: expected finite (lo, hi) with lo < 0 <= hi (the car must be "
                f"able to brake), got {self.accel_bounds}"
            )
        self._check_layout()
        lo, hi = self.steer_bounds
        if not (-math.pi / 2 < lo < hi < math.pi / 2):
            raise ValueError(
                f"SolveParams.steer_bounds: expected wheel angles -pi/2 < lo < hi < pi/2 rad, got "
                f"{self.steer_bounds}"
            )
        self._check_disturbance()

    def _check_disturbance(self) -> None:
        known = KinematicCar._DISTURBANCES + KinematicCar._PER_SPEED
        unknown = sorted(set(self.disturbance) - set(known))
        if unknown:
            raise ValueError(
                f"SolveParams.disturbance: unknown bound {unknown[0]!r}; known: {', '.join(known)}"
            )
        _ = self.dynamics  # checks every box (KinematicCar raises naming the bad one)
        if self.braking < 0.1 * abs(self.accel_bounds[0]):
            raise ValueError(
                f"SolveParams.disturbance: at {self.speed_max:g} m/s the accel disturbance leaves "
                f"{self.braking:.2f} m/s^2 of the car's {abs(self.accel_bounds[0]):g} m/s^2 braking; "
                "expected at least a tenth of it (the overlap is the stopping distance)"
            )

    def _check_layout(self) -> None:
        if self.lookup not in LOOKUPS:
            raise ValueError(f"SolveParams.lookup: expected one of {LOOKUPS}, got {self.lookup!r}")
        if self.layout not in LAYOUTS:
            raise ValueError(f"SolveParams.layout: expected one of {LAYOUTS}, got {self.layout!r}")
        if self.layout == "release" and self.xy_nodes is None:
            raise ValueError("SolveParams.xy_nodes: the 'release' layout needs fixed x, y node counts")
        if self.xy_nodes is not None and (len(self.xy_nodes) != 2 or min(self.xy_nodes) < 2):
            raise ValueError(f"SolveParams.xy_nodes: expected two node counts >= 2, got {self.xy_nodes}")
        span = self.heading_span
        if span is not None and not (0 < span <= math.pi / 2):
            raise ValueError(f"SolveParams.heading_span: expected an angle in (0, pi/2] rad, got {span}")

    @property
    def dynamics(self) -> KinematicCar:
        boxes = {name: (float(lo), float(hi)) for name, (lo, hi) in self.disturbance.items()}
        return KinematicCar(
            wheelbase=self.wheelbase,
            accel_bounds=tuple(self.accel_bounds),  # type: ignore[arg-type]
            steer_bounds=tuple(self.steer_bounds),  # type: ignore[arg-type]
            speed_bounds=(0.0, self.speed_max),
            **boxes,  # type: ignore[arg-type]
        )

    @property
    def braking(self) -> float:
        """The deceleration the car is sure of at top speed: full braking less the largest
        accel disturbance (``-accel_bounds[0]`` for the nominal car)."""
        worst = max(0.0, self.dynamics.disturbance_box(self.speed_max)[0][1])
        return abs(self.accel_bounds[0]) - worst

    @property
    def settings(self) -> SolverSettings:
        return SolverSettings.with_accuracy(
            self.accuracy,
            convergence_tolerance=self.convergence_tolerance,
            convergence_floor=self.convergence_floor,
            max_horizon=self.max_horizon,
        )

    @property
    def backward_speed_max(self) -> float:
        """The fastest a car heading against the race direction may go for its value to be
        answered: its stopping distance must fit in the upstream stretch of the grid. Faster
        backward states are outside what the grids know (unsafe at lookup), exactly as forward
        states would be without the downstream overlap."""
        return math.sqrt(2.0 * max(self.braking, 0.0) * self.upstream)

    @property
    def downstream(self) -> float:
        """The overlap actually used: by default the stopping distance at top speed plus a cell."""
        if self.overlap is not None:
            return self.overlap
        return stopping_distance(self.speed_max, -self.braking) + self.cell_size

    def to_dict(self) -> dict:
        """As a JSON object; without ``disturbance`` for the nominal car, so its files and
        partial solves read as they did before solves had a disturbance."""
        d = dataclasses.asdict(self)
        d["accel_bounds"] = list(self.accel_bounds)
        d["steer_bounds"] = list(self.steer_bounds)
        d["xy_nodes"] = None if self.xy_nodes is None else list(self.xy_nodes)
        if self.disturbance:
            d["disturbance"] = {k: list(v) for k, v in self.disturbance.items()}
        else:
            del d["disturbance"]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> SolveParams:
        """Also reads files written before layout, xy_nodes, heading_span and lookup existed:
        their defaults are what those files were solved and looked up with."""
        d = dict(d)
        d["accel_bounds"] = tuple(d["accel_bounds"])
        d["steer_bounds"] = tuple(d["steer_bounds"])
        if d.get("xy_nodes") is not None:
            d["xy_nodes"] = tuple(d["xy_nodes"])
        d["disturbance"] = {str(k): tuple(v) for k, v in d.get("disturbance", {}).items()}
        return cls(**d)

    def describe_disturbance(self) -> str:
        """One line: the disturbance bounds, or "none (the nominal car)"."""
        if not self.disturbance:
            return "none (the nominal car)"
        return ", ".join(
            f"{k.replace('_disturbance', '')} [{lo:g}, {hi:g}]" for k, (lo, hi) in self.disturbance.items()
        )


def stopping_distance(speed: float, accel_min: float) -> float:
    """Braking distance from `speed` at the full deceleration |accel_min|."""
    return speed * speed / (2.0 * abs(accel_min))


# Resolutions chosen to meet the presets' time targets on a 2-core machine (see README):
# coarse ~1 minute and default under 10 minutes for all of Thruxton.
PRESETS: dict[str, SolveParams] = {
    "coarse": SolveParams(
        preset="coarse", cell_size=2.0, speed_nodes=11, heading_nodes=16, core_length=120.0
    ),
    "default": SolveParams(
        preset="default", cell_size=1.0, speed_nodes=16, heading_nodes=24, core_length=120.0
    ),
    "fine": SolveParams(
        preset="fine",
        cell_size=0.5,
        speed_nodes=31,
        heading_nodes=36,
        core_length=90.0,
        accuracy="medium",
    ),
    # The SPAR release's SafeSAC value (shared/L2R_TASK.md, "SafeSAC's released value"): 15 x 15
    # x 10 x 18 nodes per segment, v in [0, 30] m/s, track headings +-pi/6 (not periodic), a 0.6 s
    # horizon, a segment every ~12 m covering ~18 m, steering +-pi/18, states clipped at lookup.
    "paper": SolveParams(
        preset="paper",
        layout="release",
        xy_nodes=(15, 15),
        speed_max=30.0,
        speed_nodes=10,
        heading_nodes=18,
        heading_span=math.pi / 6,
        core_length=12.0,
        upstream=0.0,
        overlap=6.0,
        lateral_margin=1.0,
        horizon=0.6,
        steer_bounds=(-math.pi / 18, math.pi / 18),
        lookup="clip",
    ),
}


@dataclasses.dataclass(frozen=True)
class Segment:
    """One piece of the circuit and its local grid."""

    index: int
    s_begin: float
    s_end: float
    origin: tuple[float, float]  # world position of the local frame's origin
    angle: float  # world heading of the local +x axis
    grid: Grid  # (x, y, v, psi_rel)

    def to_local(self, states: np.ndarray) -> np.ndarray:
        """World states (N, 4) -> local (N, 4)."""
        psi = np.mod(states[:, 3] - self.angle + np.pi, 2 * np.pi) - np.pi
        xy = _to_frame(states[:, :2], self.origin, self.angle)
        return np.column_stack([xy, states[:, 2], psi])

    def world_xy(self, local_xy: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.angle), math.sin(self.angle)
        x, y = local_xy[..., 0], local_xy[..., 1]
        return np.stack([self.origin[0] + c * x - s * y, self.origin[1] + s * x + c * y], axis=-1)

    def to_dict(self) -> dict:
        return {
            "index": self.index,
            "s_begin": self.s_begin,
            "s_end": self.s_end,
            "origin": list(self.origin),
            "angle": self.angle,
            "grid": self.grid.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Segment:
        return cls(
            d["index"],
            d["s_begin"],
            d["s_end"],
            tuple(d["origin"]),
            d["angle"],
            Grid.from_dict(d["grid"]),
        )


def _edge_points(track: Track, s: np.ndarray) -> np.ndarray:
    """Both edges of the track at arc lengths s: (2 len(s), 2)."""
    centre = track.position(s)
    heading = track.heading(s)
    widths = track.widths(s)
    normal = np.column_stack([-np.sin(heading), np.cos(heading)])
    left = centre + normal * widths.left[:, None]
    right = centre - normal * widths.right[:, None]
    return np.concatenate([left, right])


def _to_frame(xy: np.ndarray, origin: tuple[float, float], angle: float) -> np.ndarray:
    """World points (N, 2) in a frame at `origin` whose +x axis has heading `angle`."""
    c, s = math.cos(angle), math.sin(angle)
    dx, dy = xy[:, 0] - origin[0], xy[:, 1] - origin[1]
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])


def plan_segments(track: Track, params: SolveParams) -> list[Segment]:
    """Cores of equal length tiling the lap, each with a grid covering its stretch of track."""
    count = max(1, round(track.length / params.core_length))
    core = track.length / count
    segments = []
    for i in range(count):
        s0, s1 = i * core, (i + 1) * core
        if params.layout == "release":
            origin_xy, angle, lo, hi, xy_shape = _release_rectangle(track, params, s0, s1)
        else:
            origin_xy, angle, lo, hi, xy_shape = _chord_rectangle(track, params, s0, s1)
        if params.heading_span is None:
            psi_lo, psi_hi, periodic = -math.pi, math.pi, (3,)
        else:
            psi_lo, psi_hi = _heading_range(track, params, s0, s1, angle)
            periodic = ()
        grid = Grid(
            [lo[0], lo[1], 0.0, psi_lo],
            [hi[0], hi[1], params.speed_max, psi_hi],
            [xy_shape[0], xy_shape[1], params.speed_nodes, params.heading_nodes],
            periodic_dims=periodic,
        )
        segments.append(Segment(i, s0, s1, origin_xy, angle, grid))
    return segments


Rectangle = tuple[tuple[float, float], float, np.ndarray, np.ndarray, tuple[int, int]]


def _chord_rectangle(track: Track, params: SolveParams, s0: float, s1: float) -> Rectangle:
    """hjspar's layout: chord-aligned, every edge point of the stretch plus the lateral margin."""
    h = params.cell_size
    reach = np.arange(s0 - params.upstream, s1 + params.downstream + 0.5, 0.5)
    centre = track.position(reach)
    origin = track.position(np.array([s0]))[0]
    chord = centre[-1] - centre[0]
    if np.hypot(*chord) > 1.0:
        angle = math.atan2(chord[1], chord[0])
    else:  # the stretch closes on itself: fall back to the heading at the core's start
        angle = float(track.heading(np.array([s0]))[0])
    origin_xy = (float(origin[0]), float(origin[1]))
    local = _to_frame(_edge_points(track, reach), origin_xy, angle)
    lo = np.floor((local.min(axis=0) - params.lateral_margin) / h) * h
    hi = np.ceil((local.max(axis=0) + params.lateral_margin) / h) * h
    shape = [int(round((hi[k] - lo[k]) / h)) + 1 for k in range(2)]
    if params.xy_nodes is not None:
        shape = list(params.xy_nodes)
    return origin_xy, angle, lo, hi, (shape[0], shape[1])


def _release_rectangle(track: Track, params: SolveParams, s0: float, s1: float) -> Rectangle:
    """The release's layout: the frame of the centreline point at the core's start, the rectangle
    of the window's four end boundary points, y widened by the lateral margin."""
    origin = track.position(np.array([s0]))[0]
    angle = float(track.heading(np.array([s0]))[0])
    origin_xy = (float(origin[0]), float(origin[1]))
    ends = np.array([s0 - params.upstream, s1 + params.downstream])
    local = _to_frame(_edge_points(track, ends), origin_xy, angle)
    lo, hi = local.min(axis=0), local.max(axis=0)
    lo[1] -= params.lateral_margin
    hi[1] += params.lateral_margin
    assert params.xy_nodes is not None  # checked by SolveParams
    return origin_xy, angle, lo, hi, (params.xy_nodes[0], params.xy_nodes[1])


def _heading_range(
    track: Track, params: SolveParams, s0: float, s1: float, angle: float
) -> tuple[float, float]:
    """The window's track headings relative to the frame, widened by +-heading_span."""
    assert params.heading_span is not None
    s = np.arange(s0 - params.upstream, s1 + params.downstream + 0.25, 0.5)
    relative = np.unwrap(track.heading(s)) - angle
    relative -= 2 * math.pi * round(relative[0] / (2 * math.pi))  # the first one within [-pi, pi]
    lo, hi = float(relative.min()) - params.heading_span, float(relative.max()) + params.heading_span
    if lo < -math.pi or hi > math.pi:
        raise ValueError(
            f"segment at s = {s0:.1f} m: its headings span [{lo:.2f}, {hi:.2f}] rad relative to its "
            "frame, beyond [-pi, pi]; use shorter segments or the full heading circle (no heading_span)"
        )
    return lo, hi


def segment_l(track: Track, segment: Segment) -> np.ndarray:
    """l on the segment's grid: the track's signed distance at each node's (x, y), float32."""
    gx, gy = segment.grid.coordinate_vectors[:2]
    local_xy = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1)
    l_xy = track.signed_distance(segment.world_xy(local_xy)).astype(np.float32)
    shape = segment.grid.shape
    return np.ascontiguousarray(np.broadcast_to(l_xy[:, :, None, None], shape))
