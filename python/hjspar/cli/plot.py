"""``hjspar-plot VALUE.hjv``: slices of a circuit's safety value, like the SPAR paper's Fig. 3b.

Each panel shows V over (x, y) near a point of the track for a fixed speed and a fixed heading
(relative to the track's direction there, drawn as an arrow), with the track's edges, the zero
level set (the edge of the safe set) and the safety margin's level set. Given several value
files of the same track (``hjspar-plot default.hjv paper.hjv``), it draws one row per file, the
same slices, to compare presets.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from hjspar._atomic import atomic_write, check_writable_file
from hjspar.cli._common import USAGE_ERRORS, report_error
from hjspar.track_value import TrackValue, load_track_value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hjspar-plot", description=__doc__.splitlines()[0])
    p.add_argument(
        "value", type=Path, nargs="+", help="circuit value file(s) written by hjspar-solve (one row each)"
    )
    p.add_argument("-o", "--output", type=Path, default=Path("value_slices.png"), help="PNG to write")
    p.add_argument("--s", type=float, help="arc length (m) of the slice centre (default: tightest corner)")
    p.add_argument("--speed", type=float, default=15.0, help="speed of the slices, m/s")
    p.add_argument(
        "--headings", default="-30,0,30", help="headings relative to the track direction at s, degrees"
    )
    p.add_argument("--margin", type=float, default=3.0, help="safety margin eps to draw, metres")
    p.add_argument("--window", type=float, default=60.0, help="half-width of the view, metres")
    p.add_argument("--resolution", type=float, default=0.5, help="sampling step, metres")
    return p


def tightest_corner(value: TrackValue) -> float:
    s = np.arange(0.0, value.track.length, 1.0)
    return float(s[np.argmax(np.abs(value.track.curvature(s)))])


def draw(
    values: TrackValue | list[TrackValue],
    s: float,
    speed: float,
    headings_deg: list[float],
    margin: float,
    window: float,
    resolution: float,
    output: Path,
    labels: list[str] | None = None,
) -> Path:
    """One row of slices per value (all of the same track), one column per heading."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    values = values if isinstance(values, list) else [values]
    labels = labels or [f"preset {v.params.preset}" for v in values]
    track = values[0].track
    centre = track.position(np.array([s]))[0]
    direction = float(track.heading(np.array([s]))[0])
    xs = np.arange(centre[0] - window, centre[0] + window + resolution / 2, resolution)
    ys = np.arange(centre[1] - window, centre[1] + window + resolution / 2, resolution)
    gx, gy = np.meshgrid(xs, ys, indexing="xy")
    edges = track.boundaries(1.0)
    rows, cols = len(values), len(headings_deg)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 5.0 * rows), squeeze=False)
    image = None
    for row, (value, label) in enumerate(zip(values, labels, strict=True)):
        for ax, offset in zip(axes[row], headings_deg, strict=True):
            psi = direction + np.radians(offset)
            states = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, speed), np.full(gx.size, psi)])
            v = value.interpolate(states).reshape(gx.shape)
            image = ax.pcolormesh(gx, gy, np.clip(v, -5, 10), cmap="RdYlGn", vmin=-5, vmax=10, shading="auto")
            ax.contour(gx, gy, v, levels=[0.0], colors="k", linewidths=1.5)
            ax.contour(gx, gy, v, levels=[margin], colors="b", linewidths=1.0, linestyles="--")
            for edge in (edges.left, edges.right):
                ax.plot(edge[:, 0], edge[:, 1], color="0.3", linewidth=0.8)
            arrow = 0.25 * window
            ax.annotate(
                "",
                xy=(centre[0] + arrow * np.cos(psi), centre[1] + arrow * np.sin(psi)),
                xytext=tuple(centre),
                arrowprops={"arrowstyle": "->", "color": "tab:blue", "linewidth": 2},
            )
            ax.set_xlim(xs[0], xs[-1])
            ax.set_ylim(ys[0], ys[-1])
            ax.set_aspect("equal")
            if row == 0:
                ax.set_title(f"v = {speed:g} m/s, heading {offset:+g} deg to the track")
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)" if rows == 1 or ax is not axes[row][0] else f"{label}\ny (m)")
    fig.suptitle(
        f"{track.source}: V at s = {s:.0f} m (black: V = 0, dashed blue: V = {margin:g} m)", fontsize=11
    )
    fig.colorbar(image, ax=axes.ravel().tolist(), label="V (m)", shrink=0.85)
    with atomic_write(output) as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)
    return output


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        headings = [float(h) for h in args.headings.split(",") if h.strip()]
        if not headings:
            raise ValueError("--headings: give at least one heading")
        if args.window <= 0 or args.resolution <= 0:
            raise ValueError("--window and --resolution must be positive")
        check_writable_file(args.output)
        values = [load_track_value(path) for path in args.value]
        for path, other in zip(args.value[1:], values[1:], strict=True):
            if other.track.fingerprint != values[0].track.fingerprint:
                raise ValueError(f"{path}: solved for another track than {args.value[0]}")
        s = tightest_corner(values[0]) if args.s is None else args.s
        labels = [f"{path.name} ({v.params.preset})" for path, v in zip(args.value, values, strict=True)]
        out = draw(
            values, s, args.speed, headings, args.margin, args.window, args.resolution, args.output, labels
        )
    except USAGE_ERRORS as err:
        return report_error("hjspar-plot", err)
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
