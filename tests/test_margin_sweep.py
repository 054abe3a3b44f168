"""hjspar-sweep: SafeRandom across margins, its CSV, table, figure and resume."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from hjspar.cli.sweep import main as sweep_main
from hjspar.experiments.margin_sweep import CSV_COLUMNS, parse_margins, summary_table

ISSUE_COLUMNS = ("margin", "seed", "ECP", "AATS", "interventions_per_km", "violations_per_km")


def test_margins_parse_and_bad_entries_are_named() -> None:
    assert parse_margins("none, 0,4.2") == (None, 0.0, 4.2)
    with pytest.raises(ValueError, match="'fast'"):
        parse_margins("1,fast")
    with pytest.raises(ValueError, match="not finite"):
        parse_margins("inf")


def test_the_sweep_writes_its_table_and_resumes(tmp_path: Path, oval_value_file: Path) -> None:
    args = ["--track", "oval", "--value", str(oval_value_file), "--margins", "none,3", "--seeds", "2"]
    args += ["--max-steps", "400", "--dynamics", "kinematic", "-o", str(tmp_path / "sweep")]
    assert sweep_main(args) == 0
    with open(tmp_path / "sweep" / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == CSV_COLUMNS and set(ISSUE_COLUMNS) <= set(CSV_COLUMNS)
    assert [(r["margin"], r["seed"]) for r in rows] == [
        ("none", "0"),
        ("none", "1"),
        ("3.0", "0"),
        ("3.0", "1"),
    ]
    random_rows = [r for r in rows if r["margin"] == "none"]
    assert all(float(r["interventions_per_km"]) == 0 for r in random_rows)
    shielded = [r for r in rows if r["margin"] == "3.0"]
    assert all(r["violation"] == "0" for r in shielded)  # the nominal car: the shield is exact
    assert sum(int(r["interventions"]) for r in shielded) > 0
    assert (tmp_path / "sweep" / "fig7.png").stat().st_size > 10_000
    assert "| 3.0 | 2 |" in (tmp_path / "sweep" / "sweep.md").read_text()
    stored = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "sweep" / "runs").iterdir()}
    assert len(stored) == 4
    assert sweep_main(args) == 0  # everything stored: nothing reruns
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "sweep" / "runs").iterdir()} == stored


def test_the_sweep_refuses_results_of_other_settings(tmp_path: Path, oval_value_file: Path) -> None:
    args = ["--track", "oval", "--value", str(oval_value_file), "--margins", "3", "--seeds", "1"]
    args += ["--max-steps", "50", "-o", str(tmp_path / "sweep")]
    assert sweep_main(args) == 0
    assert sweep_main([*args, "--dynamics", "kinematic"]) == 2


def test_a_missing_value_file_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = sweep_main(["--track", "oval", "--value", str(tmp_path / "no.hjv"), "-o", str(tmp_path / "s")])
    assert code == 2 and "no such file" in capsys.readouterr().err


def test_the_table_shows_a_measured_zero_and_marks_a_missing_column() -> None:
    row = {"margin": 6.5, "ECP": 100.0, "AATS": 7.6, "interventions_per_km": 3300.0}
    rows = [{**row, "violations_per_km": 0.0, "termination": "success"}, {**row, "termination": "success"}]
    line = summary_table(rows).splitlines()[-1]
    assert "| 0.0 +- 0.0 | 2/2 |" in line  # violations: the one measured zero, not n/a
    assert "| n/a |" in line  # intervention events: in neither row


def test_a_zero_rate_is_a_number_in_the_table() -> None:
    # A lap without a violation has violations_per_km 0.0: the mean is 0.0, not "n/a".
    row = {k: 0.0 for k in CSV_COLUMNS} | {"margin": 3.5, "seed": 0, "ECP": 100.0, "termination": "success"}
    assert "| 3.5 | 1 | 100.0 +- 0.0 |" in summary_table([row])
    assert "n/a" not in summary_table([row])
    assert "n/a" in summary_table([{**row, "intervention_events_per_km": ""}])  # older rows lack it
