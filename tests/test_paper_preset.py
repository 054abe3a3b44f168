"""``hjspar-solve --preset paper``: the SPAR release's SafeSAC value, its grids and its lookup."""

from __future__ import annotations

import dataclasses
import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

import hjspar
from hjspar import tracks
from hjspar.cli import solve as solve_cli
from hjspar.segments import PRESETS, SolveParams, plan_segments
from hjspar.track_value import TrackValue, load_track_value

PAPER = PRESETS["paper"]


@pytest.fixture(scope="module")
def paper_oval_file(oval: hjspar.Track, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("paper") / "oval_paper.hjv"
    assert solve_cli.main([str(tracks.bundled("oval")), "--preset", "paper", "-o", str(out)]) == 0
    return out


def linear_values(value_grid: hjspar.Grid) -> np.ndarray:
    """V = 2 + 0.05 v - 0.3 psi at every node: multilinear interpolation reproduces it exactly."""
    nodes = value_grid.states()
    return np.ascontiguousarray(2.0 + 0.05 * nodes[..., 2] - 0.3 * nodes[..., 3], dtype=np.float32)


def linear_track_value(track: hjspar.Track, params: SolveParams) -> TrackValue:
    segments = plan_segments(track, params)
    return TrackValue(track, params, segments, [linear_values(s.grid) for s in segments])


def test_paper_preset_records_every_choice_and_round_trips(oval: hjspar.Track, paper_oval_file: Path) -> None:
    value = load_track_value(paper_oval_file)
    assert value.params == PAPER and value.params.preset == "paper"
    with zipfile.ZipFile(paper_oval_file) as z, z.open("metadata.npy") as f:
        meta = json.loads(str(np.lib.format.read_array(f)))
    params = meta["params"]
    assert params["lookup"] == "clip" and params["layout"] == "release"
    assert params["xy_nodes"] == [15, 15] and params["speed_nodes"] == 10 and params["heading_nodes"] == 18
    assert params["speed_max"] == 30.0 and params["horizon"] == 0.6
    assert params["heading_span"] == pytest.approx(math.pi / 6)
    assert params["steer_bounds"] == pytest.approx([-math.pi / 18, math.pi / 18])
    assert meta["dynamics"]["params"]["steer_bounds"] == pytest.approx([-math.pi / 18, math.pi / 18])
    # a segment about every 12 m, each with its own 15 x 15 x 10 x 18 grid over ~18 m of track
    assert len(value.segments) == round(oval.length / 12.0)
    assert {s.grid.shape for s in value.segments} == {(15, 15, 10, 18)}
    assert len({(s.grid.lo, s.grid.hi) for s in value.segments}) > 1
    for stored, seg in zip(meta["segments"], value.segments, strict=True):
        assert hjspar.Grid.from_dict(stored["grid"]) == seg.grid
        assert seg.grid.lo[2] == 0.0 and seg.grid.hi[2] == 30.0
    # the safe control steers within +-pi/18: normalised, pi/18 / 0.35 rad of full lock
    s = np.array([10.0, 100.0, 200.0])
    states = np.column_stack([oval.position(s), np.full(3, 10.0), oval.heading(s)])
    steer = value.optimal_control(states)[:, 0]
    np.testing.assert_allclose(np.abs(steer), (math.pi / 18) / hjspar.vehicle.MAX_STEER)


def test_paper_heading_axis_is_the_tracks_range_and_not_periodic(oval: hjspar.Track) -> None:
    segments = plan_segments(oval, PAPER)
    for seg in segments:
        assert seg.grid.periodic == (False, False, False, False)
        s = np.linspace(seg.s_begin, seg.s_end + PAPER.downstream, 40)
        relative = np.unwrap(oval.heading(s)) - seg.angle
        relative -= 2 * math.pi * np.round(relative[0] / (2 * math.pi))
        assert seg.grid.lo[3] == pytest.approx(relative.min() - math.pi / 6, abs=0.02)
        assert seg.grid.hi[3] == pytest.approx(relative.max() + math.pi / 6, abs=0.02)
    # A periodic axis would wrap its last cell onto its first: here the values near the top of the
    # range are the exact linear ones, and a range that is not 2 pi cannot be marked periodic.
    value = linear_track_value(oval, PAPER)
    seg = segments[3]
    psi_rel = seg.grid.hi[3] - 0.4 * seg.grid.spacing[3]
    state = _world_state(seg, speed=12.0, psi_rel=psi_rel)
    assert value.interpolate(state)[0] == pytest.approx(2.0 + 0.05 * 12.0 - 0.3 * psi_rel, abs=1e-5)
    wrapped = dataclasses.replace(seg, grid=hjspar.Grid(seg.grid.lo, seg.grid.hi, seg.grid.shape, (3,)))
    with pytest.raises(ValueError, match="periodic heading axis must span 2 pi"):
        TrackValue(oval, PAPER, [wrapped, *segments[1:]], [linear_values(s.grid) for s in segments])


def _world_state(
    seg: hjspar.segments.Segment, speed: float, psi_rel: float, x_frac: float = 0.5
) -> np.ndarray:
    """A world state at the middle of the segment's core on its centreline, at speed and psi_rel."""
    lo, hi = seg.grid.lo, seg.grid.hi
    local_xy = np.array([[lo[0] + x_frac * (hi[0] - lo[0]), 0.0]])
    xy = seg.world_xy(local_xy)[0]
    return np.array([[xy[0], xy[1], speed, seg.angle + psi_rel]])


def test_clipped_lookup_answers_the_grids_edge_where_the_default_says_unsafe(oval: hjspar.Track) -> None:
    clip = linear_track_value(oval, PAPER)
    unsafe = linear_track_value(oval, dataclasses.replace(PAPER, lookup="off_grid_unsafe"))
    seg = clip.segments[clip.segment_at(50.0)]
    inside = _world_state(seg, speed=10.0, psi_rel=0.1, x_frac=0.3)
    assert clip.segment_at(float(oval.project(inside[:, :2]).s[0])) == seg.index
    expected = 2.0 + 0.05 * 10.0 - 0.3 * 0.1
    for value in (clip, unsafe):  # on the grid the policies agree
        assert value.interpolate(inside)[0] == pytest.approx(expected, abs=1e-5)
    too_fast = inside.copy()
    too_fast[0, 2] = 45.0
    beyond_heading = inside.copy()
    beyond_heading[0, 3] = seg.angle + seg.grid.hi[3] + 0.3
    v_clip, _, u_clip = clip.query(np.concatenate([too_fast, beyond_heading]))
    assert v_clip[0] == pytest.approx(2.0 + 0.05 * 30.0 - 0.3 * 0.1, abs=1e-5)  # the top speed's value
    assert v_clip[1] == pytest.approx(2.0 + 0.05 * 10.0 - 0.3 * seg.grid.hi[3], abs=1e-5)
    assert u_clip[0, 1] == 1.0  # dV/dv > 0 at the clipped state: the bang-bang law accelerates
    v_off, grad_off, u_off = unsafe.query(np.concatenate([too_fast, beyond_heading]))
    assert np.all(v_off <= -1.0) and np.all(grad_off == 0) and np.all(u_off[:, 1] == -1.0)
    assert np.all(clip.interpolate(np.array([[np.nan, 0.0, 1.0, 0.0]])) <= -1.0)  # never a NaN's


def test_files_without_a_recorded_lookup_load_as_off_grid_unsafe(
    oval_value: hjspar.TrackValue, tmp_path: Path
) -> None:
    """A file written before layout, xy_nodes, heading_span and lookup were recorded."""
    path = oval_value.save(tmp_path / "new.hjv")
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["metadata"]))
    for key in ("layout", "xy_nodes", "heading_span", "lookup"):
        del meta["params"][key]
    arrays["metadata"] = np.array(json.dumps(meta))
    old = tmp_path / "old.hjv"
    with open(old, "wb") as f:
        np.savez(f, **arrays)
    loaded = load_track_value(old)
    assert loaded.params == oval_value.params and loaded.params.lookup == "off_grid_unsafe"
    states = np.array([[1e4, 1e4, 5.0, 0.0], [0.0, 0.0, 60.0, 0.0], [0.0, 0.0, 5.0, 0.0]])
    for a, b in zip(loaded.query(states), oval_value.query(states), strict=True):
        np.testing.assert_array_equal(a, b)
    assert np.all(loaded.interpolate(states[:2]) <= -1.0)


def test_paper_preset_dry_run_names_its_choices(capsys: pytest.CaptureFixture[str]) -> None:
    assert solve_cli.main([str(tracks.bundled("oval")), "--preset", "paper", "--dry-run"]) == 0
    err = capsys.readouterr().err
    assert "lookup clip" in err and "track headings +-0.524 rad" in err and "horizon 0.6 s" in err
    with pytest.raises(ValueError, match="lookup"):
        dataclasses.replace(PAPER, lookup="wrap")


def test_plot_draws_one_row_per_value_of_the_same_track(
    oval_value: hjspar.TrackValue, paper_oval_file: Path, tmp_path: Path
) -> None:
    from hjspar.cli import plot

    default_file = oval_value.save(tmp_path / "default.hjv")
    out = tmp_path / "both.png"
    args = ["--speed", "10", "--headings", "0,30", "--window", "30", "--resolution", "1"]
    assert plot.main([str(default_file), str(paper_oval_file), "-o", str(out), *args]) == 0
    assert plot.main([str(default_file), "-o", str(tmp_path / "one.png"), *args]) == 0
    import matplotlib.image

    two_rows, one_row = matplotlib.image.imread(out), matplotlib.image.imread(tmp_path / "one.png")
    assert two_rows.shape[0] > 1.8 * one_row.shape[0] and two_rows.shape[1] == one_row.shape[1]
    twisty = tracks.load("twisty")  # a value of another track cannot share the picture
    other = linear_track_value(twisty, PAPER).save(tmp_path / "twisty.hjv")
    assert plot.main([str(default_file), str(other), "-o", str(tmp_path / "x.png"), *args]) == 2


def test_verify_starts_and_caps_speeds_as_asked(paper_oval_file: Path) -> None:
    from hjspar.verify import random_states_above, shielded_nominal_laps

    value = load_track_value(paper_oval_file)
    states = random_states_above(value, -np.inf, 500, np.random.default_rng(0), speed_max=5.0)
    assert states[:, 2].max() <= 5.0 and states[:, 2].max() > 4.0
    default_speeds = random_states_above(value, -np.inf, 500, np.random.default_rng(0))[:, 2]
    assert 0.6 * 30.0 < default_speeds.max() <= 0.7 * 30.0
    slow = shielded_nominal_laps(value, 1.0, runs=20, max_steps=50, start_speed_max=3.0, plant_speed_max=4.0)
    assert slow.start_speed < 3.0 and 0 < slow.mean_speed <= 4.0 and slow.mean_progress > 0
