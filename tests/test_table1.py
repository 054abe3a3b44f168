"""hjspar-experiment table1 at smoke scale: runs, resume, tables and figures."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hjspar.cli.experiment import main as experiment_main
from hjspar.experiments.table1 import (
    METRICS,
    Job,
    Table1Config,
    _train_config,
    agent_label,
    publish_runs,
    run_table1,
)

BASELINES = ("random", "saferandom", "classical")


def test_the_baselines_fill_both_tables_and_resume(tmp_path: Path, oval_value_file: Path) -> None:
    out = tmp_path / "table1"
    config = Table1Config(
        value=str(oval_value_file),
        track="oval",
        seeds=2,
        agents=BASELINES,
        saferandom_margin=3.0,
        dynamics="kinematic",  # the nominal model: SafeRandom must never leave
    )
    rows = run_table1(config, out)
    assert [r["agent"] for r in rows] == ["Random", "SafeRandom", "Classical (pure pursuit)"]
    random, saferandom, classical = rows
    assert saferandom["ECP_mean"] >= 100 and saferandom["violations_per_km_mean"] == 0
    assert random["ECP_mean"] < 100 and random["violations_per_km_mean"] > 0
    assert classical["AATS_mean"] > 2 * saferandom["AATS_mean"]
    assert saferandom["interventions_per_km_mean"] > 0 == random["interventions_per_km_mean"]
    with open(out / "table1.csv") as f:
        header = next(csv.reader(f))
    assert header[0] == "agent" and {f"{m}_{s}" for m in METRICS for s in ("mean", "std")} <= set(header)
    for name in ("fig4.png", "fig8.png", "fig9.png", "tables.md"):
        assert (out / name).stat().st_size > 0
    results = sorted((out / "runs").glob("*/seed*/result.json"))
    assert len(results) == 6
    stamps = [p.stat().st_mtime_ns for p in results]
    run_table1(config, out)  # all finished: nothing reruns
    assert [p.stat().st_mtime_ns for p in results] == stamps


def test_a_report_of_finished_runs_trains_nothing(tmp_path: Path, oval_value_file: Path) -> None:
    config = Table1Config(value=str(oval_value_file), track="oval", seeds=1, agents=("classical",))
    run_table1(config, tmp_path)
    more = dataclasses.replace(config, seeds=3, agents=("classical", "random"))
    rows = run_table1(more, tmp_path, report_only=True)
    assert [(r["key"], r["seeds"]) for r in rows] == [("classical", 1), ("random", 0)]
    assert (
        not (tmp_path / "runs" / "random").exists()
        and not (tmp_path / "runs" / "classical" / "seed1").exists()
    )
    assert "| Classical (pure pursuit) | 1 |" in (tmp_path / "tables.md").read_text()


def _classical_and_sac(value: Path, seeds: int) -> Table1Config:
    """The classical driver and SAC on the oval, as the CLI configures them."""
    return Table1Config(
        value=str(value),
        track="oval",
        seeds=seeds,
        agents=("classical", "sac"),
        train_overrides={"eval_max_steps": 50_000},  # what the CLI passes
    )


def test_a_report_applies_the_capped_completion_to_recorded_runs(
    tmp_path: Path, oval_value_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Runs recorded before ECP was capped at 100 (laps of 100.03 %) report 100 at most."""
    value = tmp_path / "oval.hjv"
    value.write_bytes(oval_value_file.read_bytes())
    config = _classical_and_sac(value, seeds=1)
    run_table1(dataclasses.replace(config, agents=("classical",)), tmp_path)
    laps_file = Job("classical", 0).directory(tmp_path) / "eval.json"
    laps = json.loads(laps_file.read_text())
    laps_file.write_text(json.dumps([lap | {"ECP": 100.03} for lap in laps]))
    sac = Job("sac", 0).directory(tmp_path)  # a learner's finished run, as the files it leaves
    sac.mkdir(parents=True)
    columns = "step,ECP,AATS,ED,ADE,TrA,TrE,MS,interventions_per_km,violations_per_km"
    rows = [f"{k},{ecp},30,100,1,1,0.1,9,0,0" for k, ecp in ((1, 10.0), (2, 100.03), (3, 50.0))]
    (sac / "eval.csv").write_text("\n".join([columns, *rows]) + "\n")
    (sac / "episodes.csv").write_text("step,distance_m,interventions,violation\n10,1000,0,1\n")
    (sac / "result.json").write_text(json.dumps({"agent": "sac", "seed": 0, "ECP": 53.3433}))
    classical, learner = run_table1(config, tmp_path, report_only=True)
    assert classical["ECP_mean"] == 100.0
    assert learner["ECP_mean"] == pytest.approx((10.0 + 100.0 + 50.0) / 3)
    assert learner["violations_per_km_mean"] == pytest.approx(1.0)
    (last,) = run_table1(
        dataclasses.replace(config, agents=("sac",), last_evaluations=1), tmp_path, report_only=True
    )
    assert last["ECP_mean"] == 50.0 and last["ECP_all_mean"] == pytest.approx(learner["ECP_mean"])
    value.unlink()
    argv = ["table1", "--value", str(value), "--track", "oval", "--seeds", "1"]
    argv += ["--agents", "classical,sac", "--margin", "5.5", "-o", str(tmp_path), "--report-only"]
    assert experiment_main(argv) == 0  # a report needs none of the input files
    assert "| Classical (pure pursuit) | 1 | 100.0 +- 0.0 |" in capsys.readouterr().out


def _finished_learner_run(rundir: Path, value: Path) -> None:
    """A learner's run as training leaves it: records, an event file, a lock and a checkpoint."""
    rundir.mkdir(parents=True)
    columns = "step,ECP,AATS,ED,ADE,TrA,TrE,MS,interventions_per_km,violations_per_km"
    (rundir / "eval.csv").write_text(columns + "\n5000,100,30,100,1,1,0.1,9,0,0\n")
    (rundir / "episodes.csv").write_text("step,distance_m,interventions,violation\n10,1000,0,0\n")
    (rundir / "config.json").write_text(
        json.dumps({"agent": "sac", "value": str(value), "vae": None}, indent=2)
    )
    inputs = {"value": {"path": str(value), "sha256": "ab" * 32}, "training_code": {"sha256": "cd" * 32}}
    (rundir / "inputs.json").write_text(json.dumps(inputs, indent=1))
    (rundir / "events.out.tfevents.1.vm.2.0").write_bytes(b"\0events")
    (rundir / ".lock").write_text("")
    (rundir / "checkpoint").mkdir()
    (rundir / "checkpoint" / "state.json").write_text("{}")
    (rundir / "result.json").write_text(json.dumps({"agent": "sac", "seed": 0, "ECP": 100.0}))


def test_publishing_copies_finished_runs_without_checkpoints_or_the_machines_paths(
    tmp_path: Path, oval_value_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    work, results = tmp_path / "work", tmp_path / "results"
    config = _classical_and_sac(oval_value_file, seeds=2)
    run_table1(dataclasses.replace(config, agents=("classical",), seeds=1), work)
    _finished_learner_run(Job("sac", 0).directory(work), oval_value_file.absolute())
    Job("sac", 1).directory(work).mkdir(parents=True)  # unfinished: a checkpoint, no result.json
    published = publish_runs(config, work, results)
    assert published == [Job("classical", 0), Job("sac", 0)]
    sac = Job("sac", 0).directory(results)
    assert sorted(p.name for p in sac.iterdir()) == [
        "config.json",
        "episodes.csv",
        "eval.csv",
        "inputs.json",
        "result.json",
    ]
    assert json.loads((sac / "config.json").read_text()) == {
        "agent": "sac",
        "value": oval_value_file.name,
        "vae": None,
    }
    inputs = json.loads((sac / "inputs.json").read_text())
    assert inputs["value"] == {"path": oval_value_file.name, "sha256": "ab" * 32}
    assert inputs["training_code"] == {"sha256": "cd" * 32}
    assert (sac / "eval.csv").read_bytes() == (Job("sac", 0).directory(work) / "eval.csv").read_bytes()
    assert not Job("sac", 1).directory(results).exists()
    assert (results / "experiment.json").read_bytes() == (work / "experiment.json").read_bytes()
    argv = ["table1", "--value", str(oval_value_file), "--track", "oval", "--seeds", "2"]
    argv += ["--agents", "classical,sac", "-o", str(results), "--report-only", "--runs-from", str(work)]
    assert experiment_main(argv) == 0
    out = capsys.readouterr().out
    assert "published 2 finished runs" in out and "| SAC | 1 | 100.0 +- 0.0 |" in out
    with pytest.raises(ValueError, match="same directory"):
        publish_runs(config, work, work)
    other = tmp_path / "other"
    other.mkdir()
    (other / "experiment.json").write_text(json.dumps({"track": "thruxton"}))
    with pytest.raises(ValueError, match=r"other: holds an experiment with other settings \(.*track"):
        publish_runs(config, work, other)
    assert not (other / "runs").exists()
    empty = tmp_path / "empty"
    with pytest.raises(ValueError, match=r"work: holds an experiment with other settings \(.*steps"):
        publish_runs(dataclasses.replace(config, steps=1000), work, empty)  # not the source's
    assert not empty.exists()
    older = json.loads((work / "experiment.json").read_text())  # as the campaign's frozen code wrote it
    del older["input_files"]
    older["input_paths"] = {"value": str(oval_value_file.absolute()), "vae": None}
    (work / "experiment.json").write_text(json.dumps(older, indent=1))
    publish_runs(config, work, results)
    published_settings = json.loads((results / "experiment.json").read_text())
    assert "input_paths" not in published_settings
    assert published_settings["input_files"] == {"value": oval_value_file.name, "vae": None}
    (Job("sac", 0).directory(work) / "inputs.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"inputs.json: not valid JSON"):
        publish_runs(config, work, results)


def test_publishing_is_a_report_and_names_a_bad_source(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    value = tmp_path / "v.hjv"
    value.write_bytes(b"")
    base = ["table1", "--value", str(value), "-o", str(tmp_path / "results")]
    assert experiment_main([*base, "--runs-from", str(tmp_path)]) == 2
    assert "--runs-from: only with --report-only" in capsys.readouterr().err
    assert experiment_main([*base, "--report-only", "--runs-from", str(tmp_path / "none")]) == 2
    assert "not an experiment directory" in capsys.readouterr().err


def test_other_settings_do_not_reuse_a_directory(tmp_path: Path, oval_value_file: Path) -> None:
    config = Table1Config(value=str(oval_value_file), track="oval", seeds=1, agents=("classical",))
    run_table1(config, tmp_path)
    with pytest.raises(ValueError, match="other settings.*steps"):
        run_table1(
            Table1Config(value=str(oval_value_file), track="oval", seeds=1, steps=7, agents=("classical",)),
            tmp_path,
        )


def test_a_setting_added_later_reads_as_its_default(tmp_path: Path, oval_value_file: Path) -> None:
    config = Table1Config(value=str(oval_value_file), track="oval", seeds=1, agents=("classical",))
    run_table1(config, tmp_path)
    stored = json.loads((tmp_path / "experiment.json").read_text())
    del stored["spar_margin"]  # a directory made before the setting existed
    (tmp_path / "experiment.json").write_text(json.dumps(stored))
    run_table1(config, tmp_path)
    with pytest.raises(ValueError, match="other settings.*spar_margin"):
        run_table1(dataclasses.replace(config, spar_margin=5.5), tmp_path)


def test_the_input_files_are_compared_by_content_not_by_path(tmp_path: Path, oval_value_file: Path) -> None:
    moved = tmp_path / "elsewhere.hjv"
    moved.write_bytes(oval_value_file.read_bytes())
    out = tmp_path / "experiment"
    config = Table1Config(value=str(oval_value_file), track="oval", seeds=1, agents=("classical",))
    run_table1(config, out)
    stored = json.loads((out / "experiment.json").read_text())
    assert stored["input_files"]["value"] == oval_value_file.name and "value" not in stored
    assert str(oval_value_file.parent) not in (out / "experiment.json").read_text()  # no machine path
    assert len(stored["value_sha256"]) == 64 and stored["vae_sha256"] is None
    run_table1(dataclasses.replace(config, value=str(moved)), out)  # the same file elsewhere resumes
    moved.write_bytes(oval_value_file.read_bytes() + b"\0")
    with pytest.raises(ValueError, match="other settings \\(value_sha256\\)"):
        run_table1(dataclasses.replace(config, value=str(moved)), out)


def test_a_directory_that_named_its_inputs_by_path_is_read_by_their_content(
    tmp_path: Path, oval_value_file: Path
) -> None:
    config = Table1Config(value=str(oval_value_file), track="oval", seeds=1, agents=("classical",))
    run_table1(config, tmp_path)
    stored = json.loads((tmp_path / "experiment.json").read_text())
    old = {k: v for k, v in stored.items() if not k.endswith("_sha256") and k != "input_files"}
    old |= {"value": str(oval_value_file), "vae": None, "critic": None}  # the form before hashes
    (tmp_path / "experiment.json").write_text(json.dumps(old))
    run_table1(config, tmp_path)
    old["value"] = str(tmp_path / "gone.hjv")
    (tmp_path / "experiment.json").write_text(json.dumps(old))
    with pytest.raises(ValueError, match="other settings \\(value_sha256\\)"):
        run_table1(config, tmp_path)


def test_the_spar_margin_reaches_every_spar_variant_only(oval_value_file: Path) -> None:
    config = Table1Config(
        value=str(oval_value_file), critic="critic.pt", track="oval", spar_margin=5.5, safesac_margin=4.0
    )
    variants = ("spar", "spar_algorithm1", "safesac")
    spar, algorithm1, safesac = (_train_config(config, Job(a, 0)) for a in variants)
    assert spar.spar.margin == algorithm1.spar.margin == 5.5
    assert algorithm1.spar.intervention_test == "performance_action"  # the variant is kept
    assert safesac.margin == 4.0
    default = _train_config(dataclasses.replace(config, spar_margin=None), Job("spar", 0))
    assert default.spar.margin == 3.0


def test_safesac_storing_its_shields_transitions_is_safesac_with_that_one_rule(
    oval_value_file: Path,
) -> None:
    config = Table1Config(value=str(oval_value_file), critic="critic.pt", track="oval", safesac_margin=4.5)
    release, stored, own_margin = (
        _train_config(config, Job(a, 0)) for a in ("safesac", "safesac_stored", "safesac_stored@3.5")
    )
    assert not release.store_interventions and stored.store_interventions
    assert stored.agent == "safesac" and stored.margin == 4.5 and own_margin.margin == 3.5
    differing = {k for k, v in release.to_dict().items() if stored.to_dict()[k] != v}
    assert differing == {"store_interventions"}


def test_the_hj_variants_test_v_hj_at_the_static_shields_margin(oval_value_file: Path) -> None:
    config = Table1Config(value=str(oval_value_file), critic="critic.pt", track="oval", safesac_margin=4.5)
    fallback, handover, shield, spar = (
        _train_config(config, Job(a, 0))
        for a in ("spar_hj_fallback@3.5", "spar_hj_handover", "spar_hj_shield", "spar")
    )
    assert shield.spar.hj_shield and shield.spar.hj_threshold == 4.5 and shield.spar.margin == 3.0
    assert fallback.spar.margin == 3.5 and fallback.spar.hj_threshold == 4.5  # SPAR's own eps stays its
    assert handover.spar.margin == 3.0 and handover.spar.hj_threshold == 4.5
    assert spar.spar.hj_margin is None  # the variants without the HJ value are untouched


def test_a_margin_in_the_agent_key_overrides_the_experiments_for_that_agent_alone(
    oval_value_file: Path,
) -> None:
    config = Table1Config(
        value=str(oval_value_file),
        critic="critic.pt",
        track="oval",
        agents=("safesac", "safesac@3.5", "spar", "spar@4.5", "spar_algorithm1@5"),
        spar_margin=5.5,
        safesac_margin=4.0,
    )
    margins = [
        c.margin if c.agent == "safesac" else c.spar.margin
        for c in (_train_config(config, Job(a, 0)) for a in config.agents)
    ]
    assert margins == [4.0, 3.5, 5.5, 4.5, 5.0]
    assert _train_config(config, Job("spar_algorithm1@5", 0)).spar.intervention_test == "performance_action"
    assert agent_label("spar@4.5") == "SPAR (eps 4.5)" and agent_label("spar") == "SPAR"
    with pytest.raises(ValueError, match="each agent once"):
        dataclasses.replace(config, agents=("spar@4.5", "spar@4.5"))


def test_the_runs_go_seed_major_so_partial_results_compare_every_agent(
    tmp_path: Path, oval_value_file: Path
) -> None:
    config = Table1Config(
        value=str(oval_value_file),
        track="oval",
        seeds=2,
        agents=("classical", "saferandom@2.5"),
        dynamics="kinematic",
    )
    seen: list[tuple[str, int]] = []
    rows = run_table1(config, tmp_path, progress=lambda job, _: seen.append((job.agent, job.seed)))
    assert seen == [("classical", 0), ("saferandom@2.5", 0), ("classical", 1), ("saferandom@2.5", 1)]
    assert rows[1]["agent"] == "SafeRandom (eps 2.5)"
    assert (tmp_path / "runs" / "saferandom@2.5" / "seed1" / "result.json").is_file()


def test_the_cli_names_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = experiment_main(["table1", "--value", str(tmp_path / "none.hjv"), "-o", str(tmp_path / "x")])
    assert code == 2 and "no such file" in capsys.readouterr().err
    code = experiment_main(
        ["table1", "--value", str(tmp_path), "--agents", "sac,dqn", "-o", str(tmp_path / "x")]
    )
    assert code == 2 and "unknown 'dqn'" in capsys.readouterr().err
    code = experiment_main(
        ["table1", "--value", str(tmp_path), "--last-evaluations", "0", "-o", str(tmp_path / "x")]
    )
    assert code == 2 and "last_evaluations: expected >= 1" in capsys.readouterr().err
    for agents, message in (("sac@3", "sac has no safety margin"), ("spar@x", "finite margin in metres")):
        code = experiment_main(
            ["table1", "--value", str(tmp_path), "--agents", agents, "-o", str(tmp_path / "x")]
        )
        assert code == 2 and message in capsys.readouterr().err
    code = experiment_main(
        ["table1", "--value", str(tmp_path), "--spar-margin", "nan", "-o", str(tmp_path / "x")]
    )
    assert code == 2 and "spar_margin: expected a finite" in capsys.readouterr().err


def test_learners_train_and_an_interrupted_run_resumes(tmp_path: Path, oval_value_file: Path) -> None:
    from hjspar.experiments.table1 import Job, _train_config
    from hjspar.training import Trainer

    small = {
        "warmup_steps": 100,
        "eval_interval": 100,
        "eval_max_steps": 100,
        "log_interval": 100,
        "checkpoint_interval": 10_000,
        "buffer_size": 2_000,
        "max_episode_steps": 200,
        "device": "cpu",
        "random_steps": 100,
        "sac": {"batch_size": 32},
    }
    config = Table1Config(
        value=str(oval_value_file),
        track="oval",
        steps=300,
        seeds=1,
        agents=("sac", "spar_cold"),
        train_overrides=small,
    )
    out = tmp_path / "table1"
    # A run killed at step 200: its checkpoint is there, its result.json is not.
    killed = Job("spar_cold", 0)
    trainer = Trainer(_train_config(config, killed), killed.directory(out), progress=False)
    assert trainer.run(until=200) == "stopped"
    trainer.close()
    rows = run_table1(config, out)
    assert [r["agent"] for r in rows] == ["SAC", "SPAR, no warm start"]
    with open(killed.directory(out) / "eval.csv") as f:
        steps = [int(r["step"]) for r in csv.DictReader(f)]
    assert steps == [100, 200, 300]  # resumed at 200, not restarted
    for row in rows:
        assert row["ECP_mean"] >= 0 and row["seeds"] == 1
        assert row["learning_violations_per_km_mean"] >= 0  # episodes after the 100 random steps
        assert row["second_half_violations_per_km_mean"] >= 0  # episodes ending after step 150
        assert 0 <= row["final_ECP_mean"] <= 100  # the 3 laps from distinct start points
    assert (out / "fig4.png").stat().st_size > 0
    assert (out / "critic_gap.png").stat().st_size > 0  # SPAR logged V_S - V_HJ
    tables = (out / "tables.md").read_text()
    assert "violations/km after the random phase" in tables and "## Differences" in tables
    assert "violations/km, second half" in tables
    with open(out / "differences.csv") as f:
        compared = list(csv.DictReader(f))
    assert [(r["agent"], r["against"]) for r in compared] == [("SPAR, no warm start", "SAC")] * 9
    assert {"ECP_all", "AATS_all", "second_half_violations_per_km"} <= {r["metric"] for r in compared}
    assert all(r["seeds"] == "1" for r in compared)
    assert "## Over training" in tables and "| 0-50k |" in tables
    from hjspar.experiments.table1_report import learning_windows

    windows = [w for w in learning_windows(config, out, window=200) if w["agent"] == "SAC"]
    with open(Job("sac", 0).directory(out) / "eval.csv") as f:
        ecp = [float(r["ECP"]) for r in csv.DictReader(f)]  # at steps 100, 200, 300
    assert [w["window"] for w in windows] == [(0, 200), (200, 400)]
    assert windows[0]["ECP_mean"] == pytest.approx(np.mean(ecp[:2])) and windows[1]["ECP_mean"] == ecp[2]


def test_violations_per_km_after_a_step_count_the_episodes_that_ended_after_it() -> None:
    from hjspar.experiments.table1 import violations_per_km_after

    def episode(step: int, km: float, violation: int) -> dict[str, Any]:
        return {"step": step, "distance_m": 1000 * km, "interventions": 0, "violation": violation}

    episodes = [episode(100, 1.0, 1), episode(250, 2.0, 1), episode(300, 2.0, 0), episode(400, 1.0, 1)]
    assert violations_per_km_after(episodes, 0) == pytest.approx(3 / 6)
    assert violations_per_km_after(episodes, 250) == pytest.approx(1 / 3)  # ended after step 250
    assert math.isnan(violations_per_km_after(episodes, 400))


def _row(key: str, seeds: int, **means: float) -> dict[str, Any]:
    """A summarised row: each metric's mean, and an interval of +-1 around it."""
    row: dict[str, Any] = {"agent": agent_label(key), "key": key, "seeds": seeds}
    for metric in METRICS:
        mean = means.get(metric, math.nan)
        row[f"{metric}_mean"], row[f"{metric}_ci_low"], row[f"{metric}_ci_high"] = mean, mean - 1, mean + 1
    return row


def test_every_agent_stands_beside_its_paper_row_with_whether_the_paper_lies_in_our_interval() -> None:
    from hjspar.experiments.table1_report import PAPER, against_paper

    rows = [
        _row("spar_hj_rescues", 3, ECP_all=80.0, ECP=100.0, AATS_all=35.0, violations_per_km=2.5),
        _row("safesac_stored@5", 1, ECP_all=62.0),
        _row("saferandom", 5, ECP=100.0),  # no evaluations over a run: its laps are tested
        _row("saclag", 3, ECP_all=50.0),  # no paper row
        _row("classical", 3, ECP=100.0),
    ]
    compared = {(c["agent"], c["metric"]): c for c in against_paper(rows)}
    assert {agent for agent, _ in compared} == {
        agent_label("spar_hj_rescues"),
        agent_label("safesac_stored@5"),
        "SafeRandom",
    }
    ecp = compared[(agent_label("spar_hj_rescues"), "ECP")]
    assert ecp["paper"] == PAPER["spar"]["ECP"] == 80.4 and ecp["ours_metric"] == "ECP_all"
    assert ecp["within"] is True and ecp["also"] == {"ECP": 100.0}
    assert compared[(agent_label("spar_hj_rescues"), "AATS")]["within"] is False  # 41.7 vs 35 +- 1
    assert compared[(agent_label("spar_hj_rescues"), "violations_per_km")]["within"] is False
    assert compared[(agent_label("safesac_stored@5"), "ECP")]["within"] is None  # one seed
    random_laps = compared[("SafeRandom", "ECP")]
    assert random_laps["ours_metric"] == "ECP" and random_laps["within"] is True


def test_a_claim_holds_only_where_the_interval_lies_on_its_side_of_zero() -> None:
    from hjspar.experiments.table1_report import claim_verdict

    assert claim_verdict("higher", 0.5, 3.0, 5, 5) == "holds"
    assert claim_verdict("higher", -0.5, 3.0, 5, 5) == "not resolved"
    assert claim_verdict("higher", -3.0, -0.5, 5, 5) == "does not hold"
    assert claim_verdict("lower", -3.0, -0.5, 3, 5) == "holds"
    assert claim_verdict("lower", 0.1, 0.5, 3, 5) == "does not hold"
    assert claim_verdict("not lower", -2.0, 1.0, 5, 5) == "holds (no difference resolved)"
    assert claim_verdict("not lower", -2.0, -1.0, 5, 5) == "does not hold"
    assert claim_verdict("higher", 0.5, 3.0, 2, 5).startswith("n/a")  # two seeds: no spread to speak of


def test_each_claim_reads_spar_against_the_agents_of_its_kind() -> None:
    from hjspar.experiments.table1_report import CLAIMS, claims

    def difference(agent: str, against: str, metric: str, low: float, high: float) -> dict[str, Any]:
        return {
            "agent": agent_label(agent),
            "against": agent_label(against),
            "agent_key": agent,
            "against_key": against,
            "metric": metric,
            "difference": (low + high) / 2,
            "ci_low": low,
            "ci_high": high,
            "seeds": 5,
            "against_seeds": 5,
        }

    compared = [
        difference("spar_hj_rescues", "safesac_stored", "AATS_all", -6.0, -1.0),
        difference("spar_hj_rescues", "safesac", "AATS_all", 20.0, 30.0),
        difference("spar_hj_rescues", "sac", "AATS_all", -12.0, -8.0),
        difference("spar_hj_rescues", "sac", "violations_per_km", -0.3, -0.1),
        difference("spar_hj_rescues", "sac", "ED", -1.0, 1.0),  # no claim on it
    ]
    verdicts = {(c["against_key"], c["claim"]): c["verdict"] for c in claims(compared)}
    assert verdicts == {
        ("safesac_stored", "SPAR drives faster than SafeSAC"): "does not hold",
        ("safesac", "SPAR drives faster than SafeSAC"): "holds",
        ("sac", "SPAR drives as fast as SAC"): "does not hold",
        ("sac", "SPAR is safer than SAC while learning to drive fast"): "holds",
    }
    assert {c.against for c in CLAIMS} == {"safesac", "sac"}
