"""Training checkpoints load without unpickling anything; a run directory is locked and its
inputs are checked on resume."""

from __future__ import annotations

import csv
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from hjspar import tracks
from hjspar.training import Trainer, preset
from hjspar.training.checkpoint import from_json, read_checkpoint, to_json


class _RunsCode:
    """Unpickling this creates ``marker``: what a crafted checkpoint could do."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple:
        return (os.mkdir, (str(self.marker),))


def _config(**fields: object):  # noqa: ANN202 (a TrainConfig)
    base = dict(track="oval", steps=20, warmup_steps=10, eval_interval=100, log_interval=10)
    base |= {"eval_max_steps": 200, "overlap_env_step": False}  # short laps, no env worker process
    return preset("sac", **(base | fields))


def _finished_run(rundir: Path, **fields: object) -> None:
    trainer = Trainer(_config(**fields), rundir, progress=False)
    trainer.run()
    trainer.close()


def test_json_keeps_arrays_and_rng_states_exactly() -> None:
    rng = np.random.default_rng(7)
    rng.random(3)
    data = {
        "f32": rng.standard_normal((3, 2)).astype(np.float32),
        "f64": np.array([np.pi, np.nan, -np.inf, 1e-310]),
        "scalar": np.float32(0.1),
        "flags": np.array([True, False]),
        "empty": np.zeros((0, 2), np.float32),
        "rng": rng.bit_generator.state,
        "rows": [{"ECP": 12.5, "termination": "stuck", "n": 3}],
    }
    back = from_json(json.loads(json.dumps(to_json(data))))
    for key in ("f32", "f64", "flags", "empty"):
        assert back[key].dtype == data[key].dtype and back[key].shape == data[key].shape
        np.testing.assert_array_equal(back[key], data[key])
    assert type(back["scalar"]) is np.float32 and back["scalar"] == data["scalar"]
    assert back["rows"] == data["rows"]
    again = np.random.default_rng()
    again.bit_generator.state = back["rng"]
    assert again.random() == rng.random()
    with pytest.raises(ValueError, match="dtype"):
        from_json({"__ndarray__": "|O", "shape": [1], "data": [0]})
    with pytest.raises(TypeError, match="object"):
        to_json(np.array([None], object))


def test_a_pickled_legacy_checkpoint_is_refused_unread(tmp_path: Path) -> None:
    rundir = tmp_path / "run"
    (rundir / "checkpoint").mkdir(parents=True)
    (rundir / "config.json").write_text(json.dumps(_config().to_dict()))
    torch.save(
        {"format": "hjspar.train_checkpoint", "x": _RunsCode(tmp_path / "ran")},
        rundir / "checkpoint/state.pt",
    )
    with pytest.raises(ValueError, match="older hjspar.*pickle"):
        Trainer(_config(), rundir, resume=True, progress=False)
    assert not (tmp_path / "ran").exists()
    with pytest.raises(ValueError, match="holds a checkpoint"):
        Trainer(_config(), rundir, progress=False)


def test_a_crafted_learner_file_runs_no_code(tmp_path: Path) -> None:
    rundir = tmp_path / "run"
    _finished_run(rundir)
    state = json.loads((rundir / "checkpoint/state.json").read_text())
    torch.save({"learner": _RunsCode(tmp_path / "ran")}, rundir / "checkpoint" / state["learner_file"])
    with pytest.raises(ValueError, match="not a readable learner file .it holds objects other than tensors"):
        Trainer(_config(), rundir, resume=True, progress=False)
    assert not (tmp_path / "ran").exists()


def test_checkpoint_names_stay_in_its_folder(tmp_path: Path) -> None:
    rundir = tmp_path / "run"
    _finished_run(rundir)
    path = rundir / "checkpoint/state.json"
    state = json.loads(path.read_text())
    for key, name in (
        ("replay_file", "../../replay.npz"),
        ("learner_file", "/etc/passwd"),
        ("replay_file", 3),
    ):
        path.write_text(json.dumps(state | {key: name}))
        with pytest.raises(ValueError, match=f"{key} must name a file"):
            read_checkpoint(rundir / "checkpoint")
    path.write_text(json.dumps(state | {"version": 4}))
    with pytest.raises(ValueError, match="version 4"):
        read_checkpoint(rundir / "checkpoint")
    path.write_text("{")
    with pytest.raises(ValueError, match="state.json: not a readable checkpoint"):
        read_checkpoint(rundir / "checkpoint")


def test_one_process_writes_a_run_directory(tmp_path: Path) -> None:
    first = Trainer(_config(), tmp_path / "run", progress=False)
    try:
        with pytest.raises(ValueError, match="in use by another training process"):
            Trainer(_config(), tmp_path / "run", progress=False)
        first.run()
        with pytest.raises(ValueError, match="in use"):
            Trainer(_config(), tmp_path / "run", resume=True, progress=False)
    finally:
        first.close()
    resumed = Trainer(_config(), tmp_path / "run", resume=True, progress=False)  # the lock is free again
    resumed.close()


def test_a_resume_refuses_a_changed_input_file(tmp_path: Path, oval_value_file: Path) -> None:
    value = tmp_path / "oval.hjv"
    shutil.copyfile(oval_value_file, value)
    rundir = tmp_path / "run"
    _finished_run(rundir, value=str(value))
    recorded = json.loads((rundir / "inputs.json").read_text())
    assert recorded["value"]["path"] == str(value) and len(recorded["value"]["sha256"]) == 64
    Trainer(_config(value=str(value)), rundir, resume=True, progress=False).close()  # unchanged: fine
    with open(value, "ab") as f:
        f.write(b"\0")
    with pytest.raises(ValueError, match="oval.hjv: changed since the run started"):
        Trainer(_config(value=str(value)), rundir, resume=True, progress=False)


def test_a_resume_refuses_changed_training_code(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from hjspar.training import checkpoint, trainer

    rundir = tmp_path / "run"
    _finished_run(rundir)
    recorded = json.loads((rundir / "inputs.json").read_text())
    assert recorded["training_code"] == checkpoint.training_code()  # the files this test runs
    Trainer(_config(), rundir, resume=True, progress=False).close()  # the same code: fine
    edited = {"sha256": "0" * 64, "files": recorded["training_code"]["files"]}
    monkeypatch.setattr(trainer, "training_code", lambda: edited)  # as after an edit of agents/spar.py
    with pytest.raises(ValueError, match="inputs.json: the training code changed since the run started"):
        Trainer(_config(), rundir, resume=True, progress=False)
    del recorded["training_code"]  # a run recorded before the code was: nothing to compare
    (rundir / "inputs.json").write_text(json.dumps(recorded))
    Trainer(_config(), rundir, resume=True, progress=False).close()


def test_the_training_code_digest_covers_the_learners_and_the_core(monkeypatch: pytest.MonkeyPatch) -> None:
    from hjspar.training import checkpoint

    code = checkpoint.training_code()
    assert len(code["sha256"]) == 64 and checkpoint.training_code() == code  # stable
    package = Path(checkpoint.__file__).resolve().parent.parent
    assert sorted(package.glob("_core*.so")) or sorted(package.glob("_core*.pyd"))
    without_agents = tuple(d for d in checkpoint.TRAINING_CODE if d != "agents")
    monkeypatch.setattr(checkpoint, "TRAINING_CODE", without_agents)
    fewer = checkpoint.training_code()
    assert fewer["sha256"] != code["sha256"]
    assert int(code["files"]) - int(fewer["files"]) == len(list((package / "agents").glob("*.py")))


def test_a_run_ends_with_laps_from_distinct_start_points_once(tmp_path: Path) -> None:
    rundir = tmp_path / "run"
    _finished_run(rundir, final_laps=2)
    with open(rundir / "final_laps.csv") as f:
        laps = list(csv.DictReader(f))
    length = tracks.load("oval").length
    assert [float(r["start_s"]) for r in laps] == pytest.approx([length / 3, 2 * length / 3])
    assert all(int(r["step"]) == 20 and float(r["ECP"]) >= 0 for r in laps)
    stamp = (rundir / "final_laps.csv").stat().st_mtime_ns
    resumed = Trainer(_config(final_laps=2), rundir, resume=True, progress=False)
    resumed.run()  # finished: the laps are not run again
    resumed.close()
    assert (rundir / "final_laps.csv").stat().st_mtime_ns == stamp
    _finished_run(tmp_path / "none", final_laps=0)
    assert not (tmp_path / "none" / "final_laps.csv").exists()


def test_a_run_shorter_than_the_eval_interval_still_ends_evaluated(tmp_path: Path) -> None:
    _finished_run(tmp_path / "run")  # 20 steps, eval_interval 100
    rows = (tmp_path / "run" / "eval.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].startswith("20,")
    resumed = Trainer(_config(), tmp_path / "run", resume=True, progress=False)
    resumed.run()  # nothing left to train: the evaluation is not repeated
    resumed.close()
    assert len((tmp_path / "run" / "eval.csv").read_text().splitlines()) == 2
