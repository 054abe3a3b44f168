"""Track geometry: arc length, projection, widths and the exact signed distance to the edges."""

from __future__ import annotations

import math
import pickle
from pathlib import Path

import numpy as np
import pytest
from matplotlib.path import Path as PolygonPath

import hjspar
from hjspar import Track
from hjspar.tracks import NAMES, bundled

RADIUS = 60.0
W_LEFT, W_RIGHT = 5.0, 7.0


def circle_rows(n: int = 480, clockwise: bool = False) -> np.ndarray:
    angle = 2 * np.pi * np.arange(n) / n
    if clockwise:
        angle = -angle
    return np.stack(
        [RADIUS * np.cos(angle), RADIUS * np.sin(angle), np.full(n, W_RIGHT), np.full(n, W_LEFT)],
        axis=1,
    )


@pytest.fixture(scope="module")
def ring() -> Track:
    """A counter-clockwise circle: its left edge is the inner circle."""
    return Track.from_points(circle_rows())


@pytest.fixture(scope="module")
def twisty() -> Track:
    return Track.from_csv(bundled("twisty"))


def annulus_distance(xy: np.ndarray, inner: float, outer: float) -> np.ndarray:
    r = np.hypot(xy[..., 0], xy[..., 1])
    return np.minimum(r - inner, outer - r)


def test_circle_length_curvature_heading(ring: Track) -> None:
    assert ring.length == pytest.approx(2 * math.pi * RADIUS, rel=1e-7)
    assert not ring.clockwise
    s = np.linspace(0, ring.length, 97, endpoint=False)
    np.testing.assert_allclose(ring.curvature(s), 1 / RADIUS, rtol=1e-4)
    angle = s / RADIUS
    np.testing.assert_allclose(
        ring.position(s), RADIUS * np.stack([np.cos(angle), np.sin(angle)], -1), atol=1e-5
    )
    expected = np.angle(np.exp(1j * (angle + np.pi / 2)))
    np.testing.assert_allclose(np.cos(ring.heading(s) - expected), 1.0, atol=1e-10)
    assert np.all((ring.heading(s) > -np.pi) & (ring.heading(s) <= np.pi))


def test_arc_length_parameterisation(twisty: Track) -> None:
    s = np.linspace(0, twisty.length, 2001)[:-1]
    h = 1e-4
    speed = np.linalg.norm(twisty.position(s + h) - twisty.position(s - h), axis=-1) / (2 * h)
    np.testing.assert_allclose(speed, 1.0, atol=1e-6)
    # s wraps: position(s + length) is position(s).
    np.testing.assert_allclose(twisty.position(s + twisty.length), twisty.position(s), atol=1e-9)
    np.testing.assert_allclose(twisty.position(s - twisty.length), twisty.position(s), atol=1e-9)


def test_signed_distance_matches_annulus_closed_form(ring: Track) -> None:
    rng = np.random.default_rng(1)
    xy = rng.uniform(-90, 90, size=(20000, 2))
    xy = np.concatenate([xy, rng.uniform(-2000, 2000, size=(500, 2))])  # far outside the index
    exact = annulus_distance(xy, RADIUS - W_LEFT, RADIUS + W_RIGHT)
    got = ring.signed_distance(xy)
    assert ring.distance_tolerance < 1e-3
    np.testing.assert_allclose(got, exact, atol=ring.distance_tolerance + 1e-6)
    clear = np.abs(exact) > 2e-3
    assert np.array_equal(got[clear] > 0, exact[clear] > 0)


def test_clockwise_circle_swaps_edges() -> None:
    track = Track.from_points(circle_rows(clockwise=True))
    assert track.clockwise
    # Clockwise, the left edge is the outer one.
    xy = np.array([[RADIUS + W_LEFT - 1.0, 0.0], [RADIUS - W_RIGHT + 1.0, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(track.signed_distance(xy), [1.0, 1.0, -(RADIUS - W_RIGHT)], atol=1e-3)


def test_signed_distance_agrees_with_brute_force(twisty: Track) -> None:
    """The bucket index finds exactly the nearest polyline segment, and the sign agrees with an
    independent inside test (inside the outer polygon, outside the inner one)."""
    native = twisty._native
    left, right = native.boundary("left")[:, 1:], native.boundary("right")[:, 1:]
    rng = np.random.default_rng(2)
    lo, hi = np.minimum(left.min(0), right.min(0)) - 30, np.maximum(left.max(0), right.max(0)) + 30
    xy = rng.uniform(lo, hi, size=(1200, 2))
    ends = [np.stack([p, np.roll(p, -1, axis=0)], axis=1) for p in (left, right)]
    segments = np.concatenate(ends)  # (M, 2 ends, 2)
    a, d = segments[:, 0], segments[:, 1] - segments[:, 0]
    brute = np.empty(len(xy))
    for chunk in np.array_split(np.arange(len(xy)), 12):
        rel = xy[chunk, None, :] - a[None]
        u = np.clip(np.sum(rel * d, -1) / np.sum(d * d, -1), 0, 1)
        brute[chunk] = np.min(np.linalg.norm(rel - u[..., None] * d, axis=-1), axis=1)
    got = twisty.signed_distance(xy)
    np.testing.assert_allclose(np.abs(got), brute, atol=1e-9)
    # Counter-clockwise: the right edge is the outer polygon.
    inside = PolygonPath(right).contains_points(xy) & ~PolygonPath(left).contains_points(xy)
    clear = brute > 1e-6
    assert np.array_equal((got > 0)[clear], inside[clear])


def test_projection_round_trip(twisty: Track) -> None:
    rng = np.random.default_rng(3)
    s = rng.uniform(0, twisty.length, 5000)
    left, right = twisty.widths(s)
    lateral = rng.uniform(-0.95, 0.95, s.size) * np.where(rng.random(s.size) < 0.5, left, right)
    heading = twisty.heading(s)
    normal = np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
    xy = twisty.position(s) + lateral[:, None] * normal
    proj = twisty.project(xy)
    ds = np.abs(proj.s - s)
    np.testing.assert_allclose(np.minimum(ds, twisty.length - ds), 0, atol=1e-6)
    np.testing.assert_allclose(proj.lateral, lateral, atol=1e-6)
    np.testing.assert_allclose(np.cos(proj.heading - heading), 1.0, atol=1e-10)
    # On the track, the signed distance is the smaller of the two distances to the edges there
    # (every corner of twisty is wider than the track, so the nearest edge point is this one).
    assert np.all(twisty.signed_distance(xy) > 0)


def test_projection_finds_the_nearest_centreline_point(twisty: Track) -> None:
    """Against a brute-force search over centreline samples 2 cm apart: never farther than the
    best sample, and at the same place along the track."""
    rng = np.random.default_rng(5)
    samples_s = np.arange(0, twisty.length, 0.02)
    samples = twisty.position(samples_s)
    xy = twisty.position(rng.uniform(0, twisty.length, 400)) + rng.normal(0, 6, (400, 2))
    proj = twisty.project(xy)
    found = np.linalg.norm(twisty.position(proj.s) - xy, axis=1)
    np.testing.assert_allclose(found, np.abs(proj.lateral), atol=1e-9)
    for k in range(len(xy)):
        gaps = np.linalg.norm(samples - xy[k], axis=1)
        best = int(np.argmin(gaps))
        assert found[k] <= gaps[best] + 1e-9
        ds = abs(proj.s[k] - samples_s[best])
        assert min(ds, twisty.length - ds) < 0.05 or found[k] > gaps[best] - 1e-6


def test_widths_interpolate_without_overshoot() -> None:
    rows = circle_rows(120)
    rows[::10, 3] = 9.0  # spikes in the left width
    track = Track.from_points(rows)
    s = np.linspace(0, track.length, 5000, endpoint=False)
    left, right = track.widths(s)
    assert left.min() >= W_LEFT - 1e-12 and left.max() <= 9.0 + 1e-12
    np.testing.assert_allclose(right, W_RIGHT)
    knot_s = track.project(rows[:, :2]).s
    np.testing.assert_allclose(track.widths(knot_s).left, rows[:, 3], atol=1e-9)


def test_boundaries_sit_at_the_widths(twisty: Track) -> None:
    b = twisty.boundaries(spacing=1.0)
    np.testing.assert_array_equal(b.left[0], b.left[-1])
    for edge, sign in ((b.left, 1.0), (b.right, -1.0)):
        proj = twisty.project(edge[:-1])
        widths = twisty.widths(proj.s)
        np.testing.assert_allclose(
            proj.lateral, sign * (widths.left if sign > 0 else widths.right), atol=1e-6
        )
        atol = twisty.distance_tolerance + 1e-9
        np.testing.assert_allclose(twisty.signed_distance(edge), 0.0, atol=atol)


def test_batched_queries_keep_shapes_and_match_single_calls(twisty: Track) -> None:
    rng = np.random.default_rng(4)
    xy = twisty.position(rng.uniform(0, twisty.length, (50, 200))) + rng.normal(0, 4, (50, 200, 2))
    d = twisty.signed_distance(xy)
    assert d.shape == (50, 200)
    singles = np.array([twisty.signed_distance(p) for p in xy.reshape(-1, 2)[:300]])
    np.testing.assert_array_equal(d.reshape(-1)[:300], singles)
    proj = twisty.project(xy)
    assert proj.s.shape == proj.lateral.shape == proj.heading.shape == (50, 200)
    assert twisty.position(3.0).shape == (2,)
    assert np.ndim(twisty.curvature(3.0)) == 0


def test_constructor_points_to_the_factories() -> None:
    with pytest.raises(TypeError, match="Track.from_csv"):
        Track("track_data/oval.csv")  # type: ignore[arg-type]


def test_bad_query_input_is_rejected(twisty: Track) -> None:
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\)"):
        twisty.signed_distance(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        twisty.project([[0.0, np.nan]])
    with pytest.raises(ValueError, match="non-finite"):
        twisty.position([1.0, np.inf])
    with pytest.raises(ValueError, match="spacing"):
        twisty.boundaries(0.0)


def test_csv_round_trip_keeps_fingerprint(tmp_path: Path, twisty: Track) -> None:
    out = tmp_path / "copy.csv"
    twisty.to_csv(out)
    again = Track.from_csv(out)
    assert again.fingerprint == twisty.fingerprint
    np.testing.assert_array_equal(again.points, twisty.points)
    assert out.read_text().startswith("# x_m,y_m,w_tr_right_m,w_tr_left_m\n")
    assert [p.name for p in tmp_path.iterdir()] == ["copy.csv"]  # no temporary left behind
    moved = twisty.points.copy()
    moved[0, 0] += 1e-9
    assert Track.from_points(moved).fingerprint != twisty.fingerprint


def test_pickles_for_worker_processes(twisty: Track) -> None:
    copy = pickle.loads(pickle.dumps(twisty))
    assert copy.fingerprint == twisty.fingerprint and copy.source == twisty.source
    xy = twisty.position(np.linspace(0, twisty.length, 50)) + 1.5
    np.testing.assert_array_equal(copy.signed_distance(xy), twisty.signed_distance(xy))


def test_points_are_read_only_and_repr_is_useful(twisty: Track) -> None:
    with pytest.raises(ValueError):
        twisty.points[0, 0] = 1.0
    text = repr(twisty)
    assert "twisty.csv" in text and f"{twisty.length:.1f} m" in text and "counter-clockwise" in text


def test_bundled_tracks_exist_and_load() -> None:
    for name in NAMES:
        path = bundled(name)
        assert path.is_file()
        assert hjspar.tracks.load(name).length > 100
    with pytest.raises(ValueError, match="unknown bundled track"):
        bundled("monza")


def test_installed_track_data_is_preferred(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    installed = tmp_path / "site-packages" / "hjspar"
    (installed / "track_data").mkdir(parents=True)
    (installed / "track_data" / "thruxton.csv").write_text(bundled("thruxton").read_text())
    monkeypatch.setattr(hjspar.tracks, "_PACKAGE", installed)
    assert hjspar.tracks.data_dir() == installed / "track_data"
    monkeypatch.setattr(hjspar.tracks, "_PACKAGE", tmp_path / "nowhere" / "a" / "hjspar")
    with pytest.raises(FileNotFoundError, match="track_data folder is missing"):
        hjspar.tracks.data_dir()
