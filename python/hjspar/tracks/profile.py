"""Circuits drawn from a curvature profile: sections of given length, heading change and tightest
radius are turned into a smooth curvature function of arc length, integrated into a centreline,
and closed exactly (position and heading) by a small smooth correction of the curvature.

Each turning section gets a flat-topped curvature bump: raised-cosine ramps (at most ``ramp``
metres long) up to ``1 / min_radius``, a plateau, and ramps back down, centred in the section,
with the area (the heading change) exact. Widths are the sections' widths, blended over ``ramp``
metres at section boundaries; the centreline is mid-track (left and right widths are equal).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hjspar.track import Track

# Integration step of the profile (m): fine enough that the trapezoidal rule's error in position
# is far below the rounding of the track files.
_FINE_STEP = 0.05
# Decimals written for coordinates and widths (1 micrometre: coarser rounding shows up as noise
# in the spline's curvature, about rounding / spacing^2).
_DECIMALS = 6


@dataclass(frozen=True)
class Section:
    """A stretch of track in race direction. ``turn_deg`` is the heading change (positive left);
    ``min_radius`` the tightest radius in it (ignored when the section does not turn)."""

    length: float
    turn_deg: float
    min_radius: float
    width: float

    def __post_init__(self) -> None:
        if not self.length > 0 or not self.width > 0:
            raise ValueError(f"Section: length and width must be positive, got {self}")
        if self.turn_deg != 0 and not self.min_radius > 0:
            raise ValueError(f"Section: a turning section needs a positive min_radius, got {self}")
        if self.plateau_area > self.length:
            raise ValueError(
                f"Section: turning {self.turn_deg} deg at radius {self.min_radius} m needs "
                f"{self.plateau_area:.1f} m of arc, more than the section's {self.length} m"
            )

    @property
    def turn(self) -> float:
        return math.radians(self.turn_deg)

    @property
    def plateau_area(self) -> float:
        """Length of arc at the tightest radius that turns the whole heading change."""
        return abs(self.turn) * self.min_radius if self.turn_deg != 0 else 0.0


def _bump(u: np.ndarray, length: float, area: float, ramp: float) -> np.ndarray:
    """A flat-topped bump of height 1 on [0, length] whose integral is ``area``: ramps of length
    r = min(ramp, area, length - area) and a plateau of area - r, centred."""
    r = min(ramp, area, length - area)
    plateau = area - r
    start = 0.5 * (length - (2 * r + plateau))
    x = u - start
    up = np.clip(x / r, 0.0, 1.0) if r > 0 else (x >= 0).astype(float)
    down = np.clip((2 * r + plateau - x) / r, 0.0, 1.0) if r > 0 else (x <= plateau).astype(float)
    return 0.5 * (1 - np.cos(np.pi * np.minimum(up, down)))


def curvature_profile(sections: Sequence[Section], s: np.ndarray, ramp: float) -> np.ndarray:
    """Signed curvature (1/m, positive left) at arc lengths s in [0, total length)."""
    kappa = np.zeros_like(s)
    start = 0.0
    for sec in sections:
        inside = (s >= start) & (s < start + sec.length)
        if sec.turn_deg != 0:
            peak = math.copysign(1.0 / sec.min_radius, sec.turn)
            kappa[inside] = peak * _bump(s[inside] - start, sec.length, sec.plateau_area, ramp)
        start += sec.length
    return kappa


def width_profile(sections: Sequence[Section], s: np.ndarray, ramp: float) -> np.ndarray:
    """Full track width at arc lengths s (a uniform grid over the loop), each section's width
    blended into the next by a periodic moving average ``ramp`` metres wide."""
    edges = np.cumsum([0.0] + [sec.length for sec in sections])
    index = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(sections) - 1)
    raw = np.array([sec.width for sec in sections])[index]
    step = s[1] - s[0]
    half = max(1, round(0.5 * ramp / step))
    kernel = np.ones(2 * half + 1) / (2 * half + 1)
    padded = np.concatenate([raw[-half:], raw, raw[:half]])
    return np.convolve(padded, kernel, mode="valid")


def _integrate(kappa: np.ndarray, step: float, heading0: float) -> tuple[np.ndarray, ...]:
    """Heading and position along s by the trapezoidal rule, from the origin."""
    heading = heading0 + np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * step)])
    cos, sin = np.cos(heading), np.sin(heading)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (cos[1:] + cos[:-1]) * step)])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (sin[1:] + sin[:-1]) * step)])
    return heading, x, y


def _closure_error(kappa: np.ndarray, step: float, heading0: float, turns: int) -> np.ndarray:
    heading, x, y = _integrate(kappa, step, heading0)
    return np.array([heading[-1] - heading0 - 2 * math.pi * turns, x[-1], y[-1]])


def close_loop(kappa: np.ndarray, s: np.ndarray, heading0: float, max_iter: int = 20) -> np.ndarray:
    """Adds c0 + c1 cos(2 pi s / L) + c2 sin(2 pi s / L) to the curvature (a correction spread
    round the whole loop, so no corner changes visibly) with c solving the three closure
    conditions: the end meets the start in heading (a whole number of turns) and position.
    ``s`` holds the nodes 0..L inclusive."""
    step = s[1] - s[0]
    phase = 2 * math.pi * s / s[-1]
    basis = np.stack([np.ones_like(s), np.cos(phase), np.sin(phase)])
    turns = round(float(np.sum(0.5 * (kappa[1:] + kappa[:-1]))) * step / (2 * math.pi))
    if turns == 0:
        raise ValueError("close_loop: the sections do not turn round a loop (total heading change ~0)")
    coeff = np.zeros(3)
    for _ in range(max_iter):
        error = _closure_error(kappa + coeff @ basis, step, heading0, turns)
        if np.max(np.abs(error)) < 1e-9:
            return kappa + coeff @ basis
        jacobian = np.empty((3, 3))
        for k in range(3):
            delta = np.zeros(3)
            delta[k] = 1e-7
            jacobian[:, k] = (
                _closure_error(kappa + (coeff + delta) @ basis, step, heading0, turns) - error
            ) / 1e-7
        coeff -= np.linalg.solve(jacobian, error)
    raise ValueError("close_loop: the closure correction did not converge; check the sections")


def build_circuit(
    sections: Sequence[Section],
    start_heading_deg: float,
    spacing: float = 0.5,
    ramp: float = 15.0,
) -> np.ndarray:
    """Track rows (N, 4) ``x, y, w_right, w_left`` about ``spacing`` metres apart, starting at
    the origin with the given heading; the loop closes implicitly."""
    total = sum(sec.length for sec in sections)
    n_fine = round(total / _FINE_STEP)
    s = np.linspace(0.0, total, n_fine + 1)
    heading0 = math.radians(start_heading_deg)
    kappa = close_loop(curvature_profile(sections, s, ramp), s, heading0)
    _, x, y = _integrate(kappa, s[1] - s[0], heading0)
    width = width_profile(sections, s[:-1], ramp)
    # Rows every `every` fine steps, the closing node (== the first) left out.
    every = max(1, round(spacing / (s[1] - s[0])))
    keep = np.arange(0, n_fine, every)
    half = 0.5 * width[keep]
    rows = np.stack([x[keep], y[keep], half, half], axis=1)
    return np.round(rows, _DECIMALS)


def main(
    argv: Sequence[str] | None,
    name: str,
    build: Callable[[float], np.ndarray],
    description: str,
) -> None:
    """The command line of a circuit module: ``python -m hjspar.tracks.NAME -o FILE.csv``."""
    parser = argparse.ArgumentParser(prog=f"python -m hjspar.tracks.{name}", description=description)
    parser.add_argument("-o", "--output", type=Path, required=True, help="CSV file to write")
    parser.add_argument("--spacing", type=float, default=0.5, help="point spacing in m (0.5)")
    args = parser.parse_args(argv)
    track = Track.from_points(build(args.spacing), source=name)
    track.to_csv(args.output)
    print(f"{args.output}: {track!r}")
