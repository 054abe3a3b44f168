"""The bundled circuits: Thruxton meets the figures of shared/L2R_TASK.md, and every bundled CSV is
exactly what its generator in hjspar.tracks produces."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hjspar import Track
from hjspar.tracks import bundled, oval, profile, thruxton, twisty

# The two tight complexes (radius under 35 m): section span (m), turn direction, tightest radius.
TIGHT_CORNERS = [
    ((649, 737), "right", 21),
    ((799, 838), "left", 21),
    ((931, 970), "right", 29),
    ((3338, 3489), "right", 24),
    ((3489, 3528), "left", 13),
    ((3528, 3590), "right", 25),
]


@pytest.fixture(scope="module")
def track() -> Track:
    return Track.from_csv(bundled("thruxton"))


def tight_stretches(track: Track, limit: float = 35.0) -> list[tuple[float, float, float]]:
    """(start s, end s, signed curvature of most magnitude) of each stretch tighter than limit."""
    s = np.arange(0, track.length, 0.25)
    kappa = track.curvature(s)
    tight = np.abs(kappa) > 1 / limit
    assert not (tight[0] and tight[-1]), "a tight stretch across s = 0"
    edges = np.flatnonzero(np.diff(tight.astype(int)))
    starts, ends = edges[::2] + 1, edges[1::2] + 1
    out = []
    for a, b in zip(starts, ends, strict=True):
        k = kappa[a:b]
        out.append((float(s[a]), float(s[b - 1]), float(k[np.argmax(np.abs(k))])))
    return out


def test_length_direction_and_start(track: Track) -> None:
    assert abs(track.length - 3771.0) / 3771.0 < 0.02
    assert track.clockwise
    assert math.degrees(track.heading(0.0)) == pytest.approx(115.0, abs=1.0)


def test_bounding_box(track: Track) -> None:
    xy = track.points[:, :2]
    width, height = np.ptp(xy, axis=0)
    assert width == pytest.approx(1349, rel=0.03)
    assert height == pytest.approx(931, rel=0.03)


def test_six_tight_corners_where_the_profile_has_them(track: Track) -> None:
    stretches = tight_stretches(track)
    assert len(stretches) == len(TIGHT_CORNERS)
    for (start, end, kappa), ((lo, hi), direction, radius) in zip(stretches, TIGHT_CORNERS, strict=True):
        assert lo <= start < end <= hi
        assert (kappa < 0) == (direction == "right")
        assert 1 / abs(kappa) == pytest.approx(radius, rel=0.03)


def test_widths_as_the_profile_gives(track: Track) -> None:
    s = np.arange(0, track.length, 1.0)
    left, right = track.widths(s)
    total = left + right
    np.testing.assert_allclose(left, right)  # the centreline is mid-track
    assert total.min() >= 12.8 and total.max() <= 15.8
    assert total.mean() == pytest.approx(14.1, abs=0.1)
    # Mid-section widths match the table's means.
    for start, sec in zip(thruxton.section_starts(), thruxton.SECTIONS, strict=True):
        if sec.length >= 40:
            mid = track.widths(start + sec.length / 2)
            assert float(mid.left + mid.right) == pytest.approx(sec.width, abs=0.05)


def test_signed_distance_is_exact_on_the_true_edges(track: Track) -> None:
    assert track.distance_tolerance <= 1e-3
    for edge in track.boundaries(spacing=0.37):
        np.testing.assert_allclose(track.signed_distance(edge), 0.0, atol=track.distance_tolerance + 1e-9)


def test_point_spacing(track: Track) -> None:
    gaps = np.linalg.norm(np.diff(track.points[:, :2], axis=0, append=track.points[:1, :2]), axis=1)
    np.testing.assert_allclose(gaps, 0.5, atol=0.01)


def test_oval_and_twisty_measure_as_documented() -> None:
    o, t = Track.from_csv(bundled("oval")), Track.from_csv(bundled("twisty"))
    assert o.length == pytest.approx(300.0, abs=0.5) and not o.clockwise
    assert np.ptp(o.points[:, 2] + o.points[:, 3]) == 0 and o.points[0, 2] == 6.0
    assert 1 / np.abs(o.curvature(np.arange(0, o.length, 0.5))).max() == pytest.approx(28, rel=0.02)
    assert 600 <= t.length <= 900 and not t.clockwise
    radii = 1 / np.abs(t.curvature(np.arange(0, t.length, 0.25)))
    assert radii.min() == pytest.approx(12, rel=0.03)


@pytest.mark.parametrize("module", [thruxton, oval, twisty], ids=lambda m: m.__name__)
def test_bundled_csv_is_what_the_generator_draws(module) -> None:
    name = module.__name__.rsplit(".", 1)[1]
    # Equal to the file's 1e-6 m rounding (another platform's libm may land a value on the other
    # side of a rounding boundary).
    np.testing.assert_allclose(module.points(), Track.from_csv(bundled(name)).points, rtol=0, atol=2e-6)


def test_generator_command_line_writes_a_valid_track(tmp_path: Path, capsys) -> None:
    out = tmp_path / "oval.csv"
    profile.main(["-o", str(out)], "oval", oval.points, "the oval")
    assert Track.from_csv(out).fingerprint == Track.from_csv(bundled("oval")).fingerprint
    assert "length=300.0 m" in capsys.readouterr().out


def test_sections_that_cannot_turn_are_refused() -> None:
    with pytest.raises(ValueError, match="needs .* m of arc"):
        profile.Section(length=10.0, turn_deg=90.0, min_radius=20.0, width=10.0)
    with pytest.raises(ValueError, match="do not turn round a loop"):
        profile.build_circuit([profile.Section(100.0, 0.0, math.inf, 10.0)] * 4, 0.0)
