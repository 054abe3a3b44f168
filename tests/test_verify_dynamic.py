"""``hjspar.verify --dynamics dynamic``: the shield rolled out on the simulator's dynamic car."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hjspar.track_value import load_track_value
from hjspar.verify import main as verify_main
from hjspar.verify import random_states_above, shielded_laps


def test_the_dynamic_check_drives_the_simulators_car(tiny_robust_values: tuple[Path, Path]) -> None:
    value = load_track_value(tiny_robust_values[0])
    nominal = shielded_laps(value, 2.0, runs=40, max_steps=300, dynamics="nominal")
    dynamic = shielded_laps(value, 2.0, runs=40, max_steps=300, dynamics="dynamic")
    assert nominal.stayed_on_track == 1.0
    # The same starts and random actions, another car: the model gap shows (slip, steering lag).
    assert (dynamic.left_track, dynamic.worst_l) != (nominal.left_track, nominal.worst_l)
    assert dynamic.runs == 40 and 0 < dynamic.interventions < 1
    with pytest.raises(ValueError, match="dynamics: expected one of nominal, dynamic, got 'bicycle'"):
        shielded_laps(value, 2.0, runs=2, dynamics="bicycle")


def test_the_robust_value_holds_better_on_the_dynamic_car(tiny_robust_values: tuple[Path, Path]) -> None:
    nominal, robust = (load_track_value(p) for p in tiny_robust_values)
    results = [shielded_laps(v, 1.0, runs=60, max_steps=400, dynamics="dynamic") for v in (nominal, robust)]
    assert results[1].left_track < results[0].left_track


def test_verify_cli_runs_the_dynamic_car_and_rejects_bad_input(
    tiny_robust_values: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [
        str(tiny_robust_values[1]),
        "--margin",
        "2",
        "--runs",
        "5",
        "--max-steps",
        "50",
        "--dynamics",
        "dynamic",
    ]
    assert verify_main(args) == 0
    out = capsys.readouterr().out
    assert "disturbance yaw_rate_per_speed [-0.03, 0.03]" in out and "dynamic car, 5 runs at margin 2" in out
    assert verify_main([str(tmp_path / "none.hjv")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "none.hjv: not a complete hjspar track value file" in err
    assert verify_main([str(tiny_robust_values[1]), "--runs", "0"]) == 2
    assert "--runs and --max-steps must be >= 1" in capsys.readouterr().err


def test_a_margin_no_state_reaches_is_refused(tiny_robust_values: tuple[Path, Path]) -> None:
    value = load_track_value(tiny_robust_values[1])
    with pytest.raises(ValueError, match=r"only 0 of [\d,]+ random on-track states have V >= 50 m"):
        random_states_above(value, 50.0, 10, np.random.default_rng(0))
