"""Robust circuit values: ``hjspar-solve --disturbance``, its bounds and what the value file records."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from conftest import TINY
from hjspar import tracks
from hjspar.cli import solve as solve_cli
from hjspar.disturbance import parse_disturbance
from hjspar.segments import SolveParams
from hjspar.track_value import check_track_value_file, load_track_value


def test_inline_bounds_and_files_give_the_same_boxes(tmp_path: Path) -> None:
    inline = parse_disturbance("accel=-2:1, yaw_rate=0.1,lateral_velocity_per_speed=0.05")
    assert inline == {
        "accel_disturbance": (-2.0, 1.0),
        "yaw_rate_disturbance": (-0.1, 0.1),
        "lateral_velocity_disturbance_per_speed": (-0.05, 0.05),
    }
    fitted = tmp_path / "fitted.json"  # what bench/model_gap.py --bounds-out writes
    fitted.write_text(json.dumps({"quantile": 0.99, "disturbance": {"accel": [-2, 1], "yaw_rate": 0.1}}))
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps({"accel": [-2, 1], "yaw_rate": [-0.1, 0.1], "lateral_velocity": 0}))
    assert parse_disturbance(str(fitted)) == parse_disturbance(str(bare))
    assert parse_disturbance(str(bare)) == {
        "accel_disturbance": (-2.0, 1.0),
        "yaw_rate_disturbance": (-0.1, 0.1),
    }


def test_a_robust_solve_is_more_conservative_and_its_file_says_why(
    tiny_robust_values: tuple[Path, Path],
) -> None:
    nominal, robust = (load_track_value(p) for p in tiny_robust_values)
    assert nominal.params.disturbance == {} and "disturbance" not in nominal.metadata()["params"]
    assert robust.params.disturbance == {
        "yaw_rate_disturbance_per_speed": (-0.03, 0.03),
        "lateral_velocity_disturbance_per_speed": (-0.05, 0.05),
    }
    assert robust.params.dynamics.has_disturbance
    meta = check_track_value_file(tiny_robust_values[1])
    assert meta["params"]["disturbance"]["lateral_velocity_disturbance_per_speed"] == [-0.05, 0.05]
    assert meta["dynamics"]["params"]["yaw_rate_disturbance_per_speed"] == [-0.03, 0.03]
    assert "yaw_rate_per_speed [-0.03, 0.03]" in repr(robust)
    assert "none (the nominal car)" in repr(nominal)
    # The same grids, and a value that is nowhere higher on the safe set (but for the scheme's
    # dissipation, which the disturbance raises) and in places much lower.
    for a, b in zip(nominal.segments, robust.segments, strict=True):
        assert a.grid.shape == b.grid.shape and a.s_begin == b.s_begin
    pairs = list(zip(nominal.values, robust.values, strict=True))
    gap = np.concatenate([(r - n)[n >= 0] for n, r in pairs])
    assert gap.max() <= 0.05
    assert gap.min() < -1.0
    # At rest there is no disturbance (it grows with speed): the values agree there.
    at_rest = np.concatenate([(r - n)[:, :, 0].ravel() for n, r in pairs])
    assert np.abs(at_rest).max() < 1e-6


def test_solve_params_record_the_disturbance_and_the_braking_it_leaves() -> None:
    params = SolveParams(disturbance={"accel_disturbance": (-1.0, 2.0)})
    assert SolveParams.from_dict(json.loads(json.dumps(params.to_dict()))) == params
    assert params.braking == pytest.approx(14.0)
    assert params.downstream > SolveParams().downstream  # the stopping distance against d_a
    assert "disturbance" not in SolveParams().to_dict()  # nominal files read as before
    with pytest.raises(ValueError, match="unknown bound 'wind'"):
        SolveParams(disturbance={"wind": (0.0, 1.0)})
    with pytest.raises(ValueError, match="leaves 0.00 m/s\\^2 of the car's 16 m/s\\^2 braking"):
        SolveParams(disturbance={"accel_disturbance": (0.0, 16.0)})


@pytest.mark.parametrize(
    ("argument", "message"),
    [
        ("accel=0.5,wind=1", "--disturbance: unknown bound 'wind'; known: accel, yaw_rate"),
        ("accel=-0.5", "accel: expected a magnitude b >= 0 or a pair lo, hi with lo <= hi, got -0.5"),
        ("yaw_rate=0.2:-0.2", "yaw_rate: expected a magnitude b >= 0 or a pair lo, hi"),
        ("accel=lots", "--disturbance: 'accel=lots': 'lots' is not a number or lo:hi"),
        ("accel=1,accel=2", "--disturbance: 'accel' is given twice"),
        ("accel=nan", "accel: expected a magnitude b >= 0"),
        (" ", "--disturbance: expected a JSON file or bounds like accel=0.5"),
        ("missing.json", "missing.json: cannot read it"),
    ],
)
def test_bad_disturbances_are_one_line_errors(
    argument: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "x.hjv"
    code = solve_cli.main([str(tracks.bundled("oval")), "-o", str(out), *TINY, "--disturbance", argument])
    err = capsys.readouterr().err.strip()
    assert code == 2 and not out.exists()
    assert len(err.splitlines()) == 1 and err.startswith("hjspar-solve: error: ")
    assert message in err


def test_a_zero_disturbance_is_the_nominal_car(capsys: pytest.CaptureFixture[str]) -> None:
    oval = str(tracks.bundled("oval"))
    assert solve_cli.main([oval, *TINY, "--dry-run", "--disturbance", "accel=0,yaw_rate=0:0"]) == 0
    assert "disturbance none (the nominal car)" in capsys.readouterr().err
    assert solve_cli.main([oval, *TINY, "--dry-run", "--disturbance", "accel=-1:0.5"]) == 0
    assert "disturbance accel [-1, 0.5]" in capsys.readouterr().err


def test_bad_disturbance_files_are_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cases = {"text.json": "accel = 1", "list.json": "[1, 2]", "flag.json": '{"accel": true}'}
    expected = {"text.json": "not a JSON file", "list.json": "expected a JSON object of bounds, got a list"}
    expected["flag.json"] = "accel: expected a magnitude b >= 0 or a pair lo, hi with lo <= hi, got True"
    for name, text in cases.items():
        path = tmp_path / name
        path.write_text(text)
        args = [
            str(tracks.bundled("oval")),
            "-o",
            str(tmp_path / "x.hjv"),
            "--dry-run",
            "--disturbance",
            str(path),
        ]
        assert solve_cli.main(args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and f"{path}: " in err and expected[name] in err
