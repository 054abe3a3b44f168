"""Whole-circuit solves: planning, stitching, resume, lookup and the shield on the nominal car."""

from __future__ import annotations

import dataclasses
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

import hjspar
from conftest import SMALL, TINY
from hjspar import tracks
from hjspar.cli import solve as solve_cli
from hjspar.segments import SolveParams, plan_segments, segment_l, stopping_distance
from hjspar.track_solve import make_plan, parse_size, solve_track
from hjspar.track_value import load_track_value
from hjspar.verify import shielded_nominal_laps


def test_plan_cores_tile_the_lap_and_grids_cover_the_overlap(oval: hjspar.Track) -> None:
    segs = plan_segments(oval, SMALL)
    assert segs[0].s_begin == 0 and segs[-1].s_end == pytest.approx(oval.length)
    for a, b in zip(segs, segs[1:], strict=False):
        assert a.s_end == pytest.approx(b.s_begin)
    assert SMALL.downstream >= stopping_distance(SMALL.speed_max, SMALL.accel_bounds[0])
    for seg in segs:  # every centreline point of core + overlap lies inside the grid
        s = np.linspace(seg.s_begin, seg.s_end + SMALL.downstream, 50)
        xy = oval.position(np.mod(s, oval.length))
        local = seg.to_local(np.column_stack([xy, np.zeros((50, 2))]))
        g = seg.grid
        assert np.all(local[:, 0] >= g.lo[0]) and np.all(local[:, 0] <= g.hi[0])
        assert np.all(local[:, 1] >= g.lo[1]) and np.all(local[:, 1] <= g.hi[1])


def test_l_on_a_segment_grid_is_the_tracks_signed_distance(oval: hjspar.Track) -> None:
    seg = plan_segments(oval, SMALL)[1]
    l = segment_l(oval, seg)
    assert l.shape == seg.grid.shape and l.dtype == np.float32
    i, j = 7, 9
    node = np.array([[seg.grid.coordinate_vectors[0][i], seg.grid.coordinate_vectors[1][j]]])
    assert l[i, j, 2, 5] == pytest.approx(float(oval.signed_distance(seg.world_xy(node))[0]), abs=1e-5)


def on_track_states(track: hjspar.Track, rng: np.random.Generator, n: int, speed_max: float) -> np.ndarray:
    s = rng.uniform(0, track.length, n)
    w = track.widths(s)
    lateral = rng.uniform(-0.8 * w.right, 0.8 * w.left)
    h = track.heading(s)
    xy = track.position(s) + np.column_stack([-np.sin(h), np.cos(h)]) * lateral[:, None]
    return np.column_stack([xy, rng.uniform(0, speed_max, n), h + rng.uniform(-1.0, 1.0, n)])


def single_grid_value(track: hjspar.Track, params: SolveParams) -> hjspar.Value:
    """The reference: one world-frame grid over the whole track."""
    pts = track.boundaries(1.0)
    xy = np.concatenate([pts.left, pts.right])
    h = params.cell_size
    lo = np.floor((xy.min(axis=0) - params.lateral_margin) / h) * h
    hi = np.ceil((xy.max(axis=0) + params.lateral_margin) / h) * h
    shape = [int(round((hi[k] - lo[k]) / h)) + 1 for k in range(2)]
    grid = hjspar.Grid(
        [lo[0], lo[1], 0.0, -math.pi],
        [hi[0], hi[1], params.speed_max, math.pi],
        [shape[0], shape[1], params.speed_nodes, params.heading_nodes],
        periodic_dims=(3,),
    )
    gx, gy = grid.coordinate_vectors[:2]
    l_xy = track.signed_distance(np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1)).astype(np.float32)
    l = np.ascontiguousarray(np.broadcast_to(l_xy[:, :, None, None], grid.shape))
    return hjspar.solve(params.settings, params.dynamics, grid, l, horizon=params.horizon)


def test_stitched_values_agree_with_one_single_grid_solve(
    oval: hjspar.Track, oval_value: hjspar.TrackValue, rng: np.random.Generator
) -> None:
    reference = single_grid_value(oval, SMALL)
    states = on_track_states(oval, rng, 3000, SMALL.speed_max * 0.95)
    stitched, single = oval_value.interpolate(states), reference.interpolate(states)
    err = np.abs(stitched - single)
    # Both are first-order solutions on 1 m grids, in frames rotated against each other.
    assert np.median(err) < 0.15 and np.quantile(err, 0.99) < 0.6
    assert np.mean(np.sign(stitched) == np.sign(single)) > 0.97


def test_lookup_answers_in_world_frame_and_off_grid_is_unsafe(
    oval_value: hjspar.TrackValue,
) -> None:
    track = oval_value.track
    s = np.array([5.0, 50.0, 120.0])
    xy, h = track.position(s), track.heading(s)
    along = np.column_stack([xy, np.full(3, 5.0), h])
    v, grad, control = oval_value.query(along)
    assert np.all(v > 1.0) and np.all(np.isfinite(grad))
    assert np.all(np.isin(control, [-1.0, 1.0]))
    # Heading straight at the left edge from 1 m inside it at speed: unsafe.
    w = track.widths(s).left
    normal = np.column_stack([-np.sin(h), np.cos(h)])
    doomed = np.column_stack([xy + normal * (w - 1.0)[:, None], np.full(3, 12.0), h + np.pi / 2])
    assert np.all(oval_value.interpolate(doomed) < 0)
    off = np.array(
        [[1e4, 1e4, 5.0, 0.0], [xy[0, 0], xy[0, 1], SMALL.speed_max + 5.0, h[0]], [np.nan, 0, 0, 0]]
    )
    v_off, grad_off, control_off = oval_value.query(off)
    assert np.all(v_off <= -1.0) and not np.any(np.isnan(v_off))
    assert np.all(grad_off == 0) and np.all(control_off[:, 1] == -1.0)  # brake
    with pytest.raises(ValueError, match=r"\(N, 4\)"):
        oval_value.interpolate(np.zeros((2, 3)))


def test_value_file_round_trips_and_damage_is_detected(oval_value: hjspar.TrackValue, tmp_path: Path) -> None:
    path = oval_value.save(tmp_path / "v.hjv")
    loaded = load_track_value(path)
    states = on_track_states(oval_value.track, np.random.default_rng(3), 200, 15.0)
    np.testing.assert_array_equal(loaded.interpolate(states), oval_value.interpolate(states))
    assert loaded.params == oval_value.params
    with np.load(path) as raw:  # plain numpy can read it
        assert raw["segment_0000"].shape == oval_value.segments[0].grid.shape
    data = path.read_bytes()
    (tmp_path / "cut.hjv").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="not a complete hjspar track value file"):
        load_track_value(tmp_path / "cut.hjv")


def test_a_re_solve_from_another_folder_writes_the_same_bytes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No solve time and no folder in the file: its SHA-256 names the value, and the command
    that made it reproduces it."""
    for folder in ("one", "two"):
        (tmp_path / folder).mkdir()
        shutil.copy(tracks.bundled("oval"), tmp_path / folder / "oval.csv")
    absolute = tmp_path / "one" / "oval.hjv"
    assert solve_cli.main([str(tmp_path / "one" / "oval.csv"), "-o", str(absolute), *TINY]) == 0
    monkeypatch.chdir(tmp_path / "two")
    assert solve_cli.main(["oval.csv", "-o", "oval.hjv", *TINY]) == 0
    assert (tmp_path / "two" / "oval.hjv").read_bytes() == absolute.read_bytes()
    assert load_track_value(absolute).track.source == "oval.csv"


def test_interrupted_solve_resumes_with_the_missing_segments(
    oval: hjspar.Track,
    oval_value: hjspar.TrackValue,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import hjspar.track_solve as ts

    plan = make_plan(oval, SMALL)
    out = tmp_path / "r.hjv"
    real = ts._solve_segment
    calls: list[int] = []

    def failing(*args, **kwargs):
        calls.append(args[3]["index"])
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(ts, "_solve_segment", failing)
    with pytest.raises(KeyboardInterrupt):
        solve_track(plan, out, stream=None)
    assert not out.exists()
    kept = sorted((tmp_path / "r.hjv.partial").glob("segment_*.npz"))
    assert len(kept) == 2
    kept[1].write_bytes(b"damaged")  # a corrupt partial file is redone, not trusted
    calls.clear()
    monkeypatch.setattr(ts, "_solve_segment", lambda *a, **k: (calls.append(a[3]["index"]), real(*a, **k))[1])
    value = solve_track(plan, out, stream=None)
    assert calls == [1] + list(range(2, len(plan.segments)))
    assert not (tmp_path / "r.hjv.partial").exists()
    for a, b in zip(value.values, oval_value.values, strict=True):
        np.testing.assert_array_equal(a, b)

    other = make_plan(oval, dataclasses.replace(SMALL, speed_nodes=6))
    elsewhere = tmp_path / "r2.hjv"
    monkeypatch.setattr(ts, "_solve_segment", failing)
    calls.clear()
    with pytest.raises(KeyboardInterrupt):
        solve_track(plan, elsewhere, stream=None)
    with pytest.raises(ValueError, match="different track or different settings"):
        solve_track(other, elsewhere, stream=None)


def test_worker_processes_give_the_same_values(
    oval: hjspar.Track, oval_value: hjspar.TrackValue, tmp_path: Path
) -> None:
    value = solve_track(make_plan(oval, SMALL), tmp_path / "w.hjv", workers=2, stream=None)
    for a, b in zip(value.values, oval_value.values, strict=True):
        np.testing.assert_array_equal(a, b)


def test_shield_keeps_the_nominal_car_on_the_oval(oval_value: hjspar.TrackValue) -> None:
    # 1 m cells and a 0.1 s control period: the margin covers both (1.0 m lets ~3% slip out).
    result = shielded_nominal_laps(oval_value, margin=2.0, runs=200, max_steps=1500)
    assert result.stayed_on_track >= 0.99
    assert result.worst_l > 0.0


def test_parse_size() -> None:
    assert parse_size("8G") == 8 * 2**30 and parse_size("512MiB") == 512 * 2**20 and parse_size("100") == 100
    with pytest.raises(ValueError, match="max-memory"):
        parse_size("lots")


def test_cli_plans_refuses_oversized_plans_and_reports_bad_tracks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    oval_csv = str(tracks.bundled("oval"))
    assert solve_cli.main([oval_csv, "--preset", "coarse", "--dry-run"]) == 0
    err = capsys.readouterr().err
    assert "segments" in err and "cells" in err and "estimate" in err
    assert (
        solve_cli.main([oval_csv, "-o", str(tmp_path / "x.hjv"), "--preset", "coarse", "--max-memory", "1M"])
        == 2
    )
    assert "--max-memory" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,5,5\n1,0,five,5\n")
    assert solve_cli.main([str(bad)]) == 2
    message = capsys.readouterr().err
    assert "bad.csv:3" in message and "not a number" in message


def test_plot_draws_value_slices(oval_value: hjspar.TrackValue, tmp_path: Path) -> None:
    from hjspar.cli import plot

    path = oval_value.save(tmp_path / "v.hjv")
    out = tmp_path / "slices.png"
    args = [str(path), "-o", str(out), "--speed", "10", "--headings", "0,45", "--window", "30"]
    assert plot.main(args) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plot.main([str(path), "-o", str(out), "--headings", ""]) == 2
