"""Tables 1 and 4 and Figs. 4, 8 and 9 of the main experiment (``hjspar.experiments.table1``),
from the runs finished in its directory."""

from __future__ import annotations

import csv
import dataclasses
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from hjspar._atomic import atomic_write
from hjspar.experiments.statistics import bootstrap_difference_interval, bootstrap_mean_interval
from hjspar.experiments.table1 import (
    METRICS,
    Job,
    Table1Config,
    agent_kind,
    agent_label,
    agent_preset,
    as_number,
    finished_result,
    is_finished,
    lap_metric,
    per_km,
    read_csv,
)

__all__ = [
    "CLAIMS",
    "PAPER",
    "TABLE1_COLUMNS",
    "Claim",
    "against_paper",
    "claim_verdict",
    "claims",
    "differences",
    "learning_windows",
    "plot_critic_gap",
    "plot_figures",
    "summarise",
    "write_tables",
]


def _values(results: Sequence[dict[str, Any]], agent: str, metric: str) -> list[float]:
    """One number per seed: the agent's ``metric`` (NaN where a run does not have it)."""
    return [as_number(r.get(metric)) for r in results if r["agent"] == agent]


def summarise(config: Table1Config, results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per agent: ``agent`` (its label), ``seeds``, then ``<metric>_mean``, ``_std``
    (population std over seeds) and ``_ci_low`` / ``_ci_high`` (the mean's 95% bootstrap
    interval over seeds)."""
    rows = []
    for agent in config.agents:
        mine = [r for r in results if r["agent"] == agent]
        row: dict[str, Any] = {"agent": agent_label(agent), "key": agent, "seeds": len(mine)}
        for metric in METRICS:
            values = np.array(_values(mine, agent, metric))
            finite = values[np.isfinite(values)]
            row[f"{metric}_mean"] = float(finite.mean()) if finite.size else math.nan
            row[f"{metric}_std"] = float(finite.std()) if finite.size else math.nan
            row[f"{metric}_ci_low"], row[f"{metric}_ci_high"] = bootstrap_mean_interval(finite)
        rows.append(row)
    return rows


TABLE1_COLUMNS = (
    "agent",
    *(f"{m}_{s}" for m in METRICS for s in ("mean", "std", "ci_low", "ci_high")),
    "seeds",
)
DIFFERENCE_METRICS = (
    "ECP",
    "AATS",
    "ECP_all",  # over all evaluations, as the paper appears to average
    "AATS_all",
    "violations_per_km",
    "learning_violations_per_km",
    "second_half_violations_per_km",
    "interventions_per_km",
    "intervention_events_per_km",
)
DIFFERENCE_COLUMNS = (
    "agent",
    "against",
    "metric",
    "difference",
    "ci_low",
    "ci_high",
    "seeds",
    "against_seeds",
)


def differences(config: Table1Config, results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The comparisons the text makes: every SPAR agent against every SafeSAC agent and SAC,
    the difference of means over seeds with its 95% bootstrap interval."""
    learners = [a for a in config.agents if agent_preset(a) is not None]
    spar = [a for a in learners if a.startswith("spar")]
    baselines = [a for a in learners if a.startswith("safesac") or a == "sac"]
    rows = []
    for agent in spar:
        for against in baselines:
            for metric in DIFFERENCE_METRICS:
                mine, theirs = _values(results, agent, metric), _values(results, against, metric)
                difference, low, high = bootstrap_difference_interval(mine, theirs)
                rows.append(
                    {
                        "agent": agent_label(agent),
                        "against": agent_label(against),
                        "agent_key": agent,
                        "against_key": against,
                        "metric": metric,
                        "difference": difference,
                        "ci_low": low,
                        "ci_high": high,
                        "seeds": len(mine),
                        "against_seeds": len(theirs),
                    }
                )
    return rows


# The paper's Thruxton figures (Tables 1 and 4; shared/L2R_TASK.md): per agent (the preset's agent,
# or the baseline's key), metric -> value. Its safety rates are "over training"; which count of
# interventions it reports (steps or events) is not said, so both of ours stand beside it.
PAPER: dict[str, dict[str, float]] = {
    "random": {"ECP": 0.5, "AATS": 11.9},
    "saferandom": {"ECP": 100.0, "AATS": 10.9},
    "sac": {"ECP": 18.8, "AATS": 41.1},
    "safesac": {"ECP": 62.2, "AATS": 10.3, "interventions_per_km": 2.41, "violations_per_km": 0.22},
    "spar": {"ECP": 80.4, "AATS": 41.7, "interventions_per_km": 1.37, "violations_per_km": 0.11},
}
# (paper metric, ours: the metric whose 95% interval is tested, then those shown beside it)
PAPER_COMPARISONS = (
    ("ECP", ("ECP_all", "ECP")),
    ("AATS", ("AATS_all", "AATS")),
    ("interventions_per_km", ("intervention_events_per_km", "interventions_per_km")),
    ("violations_per_km", ("violations_per_km", "second_half_violations_per_km")),
)

# how the paper table names each of ours
_OURS = {
    "ECP_all": "all evaluations",
    "ECP": "last evaluations",
    "AATS_all": "all evaluations",
    "AATS": "last evaluations",
    "intervention_events_per_km": "events",
    "interventions_per_km": "intervened steps",
    "violations_per_km": "whole run",
    "second_half_violations_per_km": "second half",
}


def against_paper(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each agent's numbers beside the paper's (its agent's row, e.g. every SPAR variant beside
    SPAR): ``paper``, ``ours`` (the tested metric's mean), its 95% bootstrap interval over seeds
    and ``within``, whether the paper's figure lies in it (None with fewer than two seeds)."""
    out = []
    for row in rows:
        paper = PAPER.get(agent_kind(row["key"]))
        if paper is None or not row["seeds"]:
            continue
        for metric, candidates in PAPER_COMPARISONS:
            if metric not in paper:
                continue
            # the first with a value (the baselines have no evaluations over a run, only laps)
            tested = next((m for m in candidates if not math.isnan(row[f"{m}_mean"])), candidates[0])
            shown = [m for m in candidates if m != tested]
            low, high = row[f"{tested}_ci_low"], row[f"{tested}_ci_high"]
            within = None if row["seeds"] < 2 or math.isnan(low) else bool(low <= paper[metric] <= high)
            out.append(
                {
                    "agent": row["agent"],
                    "metric": metric,
                    "paper": paper[metric],
                    "ours_metric": tested,
                    "ours": row[f"{tested}_mean"],
                    "ci_low": low,
                    "ci_high": high,
                    "within": within,
                    "also": {m: row[f"{m}_mean"] for m in shown},
                }
            )
    return out


@dataclasses.dataclass(frozen=True)
class Claim:
    """One of the paper's comparative claims, tested on a difference of means over seeds.

    Attributes:
        text: the claim, as a sentence about SPAR.
        paper: the paper's evidence for it.
        against: the kind of agent SPAR is compared with (``"safesac"`` or ``"sac"``).
        metric: the metric of ``differences`` that tests it.
        expected: the sign the claim gives SPAR's difference: ``"higher"``, ``"lower"``, or
            ``"not lower"`` (as fast as: holds unless SPAR is resolved slower).
    """

    text: str
    paper: str
    against: str
    metric: str
    expected: Literal["higher", "lower", "not lower"]


# The paper's claims about SPAR that Table 1, Table 4 and Figs. 8-9 can test (Sections 6-7;
# shared/L2R_TASK.md has the numbers). ECP and AATS over all evaluations, as the paper averages.
CLAIMS = (
    Claim("SPAR completes more of the lap than SafeSAC", "80.4 vs 62.2% ECP", "safesac", "ECP_all", "higher"),
    Claim("SPAR drives faster than SafeSAC", "41.7 vs 10.3 km/h", "safesac", "AATS_all", "higher"),
    Claim(
        "SPAR leaves the track less often than SafeSAC",
        "0.11 vs 0.22 violations/km (Fig. 9)",
        "safesac",
        "violations_per_km",
        "lower",
    ),
    Claim(
        "SPAR needs fewer interventions than SafeSAC",
        "1.37 vs 2.41 per km (Fig. 8)",
        "safesac",
        "intervention_events_per_km",
        "lower",
    ),
    Claim("SPAR completes more of the lap than SAC", "80.4 vs 18.8% ECP", "sac", "ECP_all", "higher"),
    Claim("SPAR drives as fast as SAC", "41.7 vs 41.1 km/h", "sac", "AATS_all", "not lower"),
    Claim(
        "SPAR is safer than SAC while learning to drive fast",
        "Section 7 (no SAC rate given)",
        "sac",
        "violations_per_km",
        "lower",
    ),
)


MIN_CLAIM_SEEDS = 3  # the paper's protocol (3 seeds) is the least a verdict is read from


def claim_verdict(expected: str, low: float, high: float, seeds: int, against_seeds: int) -> str:
    """Whether the 95% interval of SPAR's difference bears the claim out: "holds", "does not
    hold" (the interval excludes 0 on the other side), "not resolved" (it spans 0), or "n/a"
    with fewer than ``MIN_CLAIM_SEEDS`` seeds on a side (resampling one or two seeds gives an
    interval that only restates them)."""
    if min(seeds, against_seeds) < MIN_CLAIM_SEEDS or math.isnan(low) or math.isnan(high):
        return f"n/a (fewer than {MIN_CLAIM_SEEDS} seeds)"
    if expected == "higher":
        return "holds" if low > 0 else "does not hold" if high < 0 else "not resolved"
    if expected == "lower":
        return "holds" if high < 0 else "does not hold" if low > 0 else "not resolved"
    return "does not hold" if high < 0 else "holds" if low > 0 else "holds (no difference resolved)"


def claims(compared: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each claim of ``CLAIMS`` for every SPAR agent against every agent of the claim's kind,
    read off the rows of :func:`differences`, with its verdict."""
    out = []
    for claim in CLAIMS:
        for d in compared:
            if d["metric"] != claim.metric or agent_kind(d["against_key"]) != claim.against:
                continue
            verdict = claim_verdict(claim.expected, d["ci_low"], d["ci_high"], d["seeds"], d["against_seeds"])
            out.append({**d, "claim": claim.text, "paper": claim.paper, "verdict": verdict})
    return out


def _claim_lines(compared: Sequence[dict[str, Any]]) -> list[str]:
    lines = [
        "| the paper's claim | its evidence | SPAR agent | against | metric | difference | 95% CI "
        "| seeds | verdict |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in claims(compared):
        value = "n/a" if math.isnan(c["difference"]) else f"{c['difference']:+.2f}"
        ci = "n/a" if math.isnan(c["ci_low"]) else f"[{c['ci_low']:+.2f}, {c['ci_high']:+.2f}]"
        lines.append(
            f"| {c['claim']} | {c['paper']} | {c['agent']} | {c['against']} | {c['metric']} | {value} "
            f"| {ci} | {c['seeds']} vs {c['against_seeds']} | {c['verdict']} |"
        )
    return lines


def _paper_lines(rows: Sequence[dict[str, Any]]) -> list[str]:
    lines = [
        "| agent | metric | paper | ours (mean over seeds) | 95% CI | paper's figure inside | also |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in against_paper(rows):
        ours = "n/a" if math.isnan(c["ours"]) else f"{c['ours']:.2f}"
        ci = "n/a" if math.isnan(c["ci_low"]) else f"[{c['ci_low']:.2f}, {c['ci_high']:.2f}]"
        within = {None: "n/a (one seed)", True: "yes", False: "no"}[c["within"]]
        also = ", ".join(f"{_OURS[m]} {v:.2f}" for m, v in c["also"].items() if not math.isnan(v))
        lines.append(
            f"| {c['agent']} | {c['metric']} | {c['paper']:g} | {_OURS[c['ours_metric']]} {ours} | {ci} "
            f"| {within} | {also} |"
        )
    return lines


def learning_windows(config: Table1Config, out: Path, window: int = 50_000) -> list[dict[str, Any]]:
    """Fig. 4 in numbers: per learner and ``window`` of training steps, the evaluations' ECP and
    AATS averaged within each finished seed, then mean and std over seeds (``ECP_mean``, ...).
    The paper reads its curves this way ("the speed of the SPAR agent starts to decrease after
    50K steps")."""
    rows = []
    for agent in config.agents:
        if agent_preset(agent) is None:
            continue
        ecp, aats = (_learner_curves(out, agent, config.seeds, key) for key in ("ECP", "AATS"))
        if ecp is None or aats is None:
            continue
        for start in range(0, config.steps, window):
            row: dict[str, Any] = {"agent": agent_label(agent), "window": (start, start + window)}
            for key, (steps, values) in (("ECP", ecp), ("AATS", aats)):
                inside = (steps > start) & (steps <= start + window)
                per_seed = values[:, inside].mean(axis=1) if inside.any() else np.array([])
                row[f"{key}_mean"] = float(per_seed.mean()) if per_seed.size else math.nan
                row[f"{key}_std"] = float(per_seed.std()) if per_seed.size else math.nan
            row["seeds"] = len(ecp[1])
            rows.append(row)
    return rows


def _window_lines(windows: Sequence[dict[str, Any]]) -> list[str]:
    spans = list(dict.fromkeys(w["window"] for w in windows))
    header = " | ".join(f"{lo // 1000}-{hi // 1000}k" for lo, hi in spans)
    lines = [f"| agent | seeds | {header} |", "|---|---|" + "---|" * len(spans)]
    for agent in dict.fromkeys(w["agent"] for w in windows):
        mine = {w["window"]: w for w in windows if w["agent"] == agent}
        empty = {"ECP_mean": math.nan, "AATS_mean": math.nan}
        cells = [
            "n/a" if math.isnan(w["ECP_mean"]) else f"{w['ECP_mean']:.1f}% / {w['AATS_mean']:.1f}"
            for w in (mine.get(span, empty) for span in spans)
        ]
        seeds = next(iter(mine.values()))["seeds"]
        lines.append(f"| {agent} | {seeds} | " + " | ".join(cells) + " |")
    return lines


def write_tables(
    rows: Sequence[dict[str, Any]],
    out: Path,
    compared: Sequence[dict[str, Any]] = (),
    windows: Sequence[dict[str, Any]] = (),
) -> None:
    """table1.csv, differences.csv and tables.md (Tables 1 and 4, the differences, the paper's
    figures beside ours, its claims with their verdicts, ECP and AATS over training)."""
    with atomic_write(out / "table1.csv", "w") as f:
        writer = csv.DictWriter(f, fieldnames=TABLE1_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    with atomic_write(out / "differences.csv", "w") as f:
        writer = csv.DictWriter(f, fieldnames=DIFFERENCE_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(compared)

    def cell(row: dict[str, Any], metric: str, digits: int = 1) -> str:
        mean, std = row[f"{metric}_mean"], row[f"{metric}_std"]
        return "n/a" if math.isnan(mean) else f"{mean:.{digits}f} +- {std:.{digits}f}"

    def interval(row: dict[str, Any], metric: str, digits: int = 1) -> str:
        low, high = row[f"{metric}_ci_low"], row[f"{metric}_ci_high"]
        return "n/a" if math.isnan(low) else f"[{low:.{digits}f}, {high:.{digits}f}]"

    table1 = [
        "| agent | seeds | ECP (%) | 95% CI | AATS (km/h) | 95% CI "
        "| ECP, all evaluations | AATS, all evaluations |",
        "|---|---|---|---|---|---|---|---|",
    ]
    table1 += [
        f"| {r['agent']} | {r['seeds']} | {cell(r, 'ECP')} | {interval(r, 'ECP')} | {cell(r, 'AATS')} "
        f"| {interval(r, 'AATS')} | {cell(r, 'ECP_all')} | {cell(r, 'AATS_all')} |"
        for r in rows
    ]
    table4 = [
        "| agent | ECP (%) | ED (s) | AATS (km/h) | ADE (m) | TrA | TrE | MS "
        "| interventions/km (steps) | interventions/km (events) | violations/km "
        "| violations/km after the random phase | violations/km, second half | episodes stuck "
        "| ECP, final laps | AATS, final laps |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cells = [cell(r, "ECP"), cell(r, "ED"), cell(r, "AATS"), cell(r, "ADE", 2), cell(r, "TrA", 2)]
        cells += [cell(r, "TrE", 2), cell(r, "MS", 1)]
        cells += [cell(r, "interventions_per_km", 2), cell(r, "intervention_events_per_km", 2)]
        cells += [cell(r, "violations_per_km", 2), cell(r, "learning_violations_per_km", 2)]
        cells += [cell(r, "second_half_violations_per_km", 2)]
        cells += [cell(r, "stuck_share", 2), cell(r, "final_ECP"), cell(r, "final_AATS")]
        table4.append(f"| {r['agent']} | " + " | ".join(cells) + " |")
    compared_lines = [
        "| agent | against | metric | difference of means | 95% CI | seeds |",
        "|---|---|---|---|---|---|",
    ]
    for d in compared:
        ci = "n/a" if math.isnan(d["ci_low"]) else f"[{d['ci_low']:+.2f}, {d['ci_high']:+.2f}]"
        value = "n/a" if math.isnan(d["difference"]) else f"{d['difference']:+.2f}"
        seeds = f"{d['seeds']} vs {d['against_seeds']}"
        compared_lines.append(f"| {d['agent']} | {d['against']} | {d['metric']} | {value} | {ci} | {seeds} |")
    text = "## Table 1\n\n" + "\n".join(table1) + "\n\n## Table 4\n\n" + "\n".join(table4) + "\n"
    if compared:
        text += "\n## Differences (95% bootstrap intervals over seeds)\n\n" + "\n".join(compared_lines) + "\n"
    paper = _paper_lines(rows)
    if len(paper) > 2:
        text += (
            "\n## Against the paper (Thruxton, its Tables 1 and 4; ECP and AATS averaged over all"
            " evaluations, as the paper appears to, the safety rates over the whole run)\n\n"
            + "\n".join(paper)
            + "\n"
        )
    claimed = _claim_lines(compared)
    if len(claimed) > 2:
        text += (
            "\n## The paper's claims (each a difference of means over seeds with its 95% bootstrap"
            " interval: holds where the interval lies on the claim's side of 0)\n\n"
            + "\n".join(claimed)
            + "\n"
        )
    if windows:
        text += (
            "\n## Over training (Fig. 4 in numbers: each window's evaluations, ECP and AATS in km/h,"
            " the mean of the seeds' means)\n\n" + "\n".join(_window_lines(windows)) + "\n"
        )
    with atomic_write(out / "tables.md", "w") as f:
        f.write(text)


# --- figures ------------------------------------------------------------------------------------


def _finished_seeds(out: Path, agent: str, seeds: int) -> list[int]:
    """The seeds below ``seeds`` whose run finished (the figures show those, as the tables do)."""
    return [s for s in range(seeds) if is_finished(Job(agent, s), out)]


def _learner_curves(out: Path, agent: str, seeds: int, key: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(steps, values (seeds, steps)) of an eval.csv column across the finished seeds."""
    curves = []
    for seed in _finished_seeds(out, agent, seeds):
        rows = read_csv(Job(agent, seed).directory(out) / "eval.csv")
        if rows:
            curves.append({int(as_number(r["step"])): lap_metric(r, key) for r in rows})
    if not curves:
        return None
    steps = sorted(set.intersection(*(set(c) for c in curves)))
    if not steps:
        return None
    return np.array(steps), np.array([[c[s] for s in steps] for c in curves])


def _window_rates(
    out: Path, agent: str, seeds: int, window: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Training interventions/km and violations/km per ``window`` steps, (seeds, windows) each."""
    per_seed = []
    for seed in _finished_seeds(out, agent, seeds):
        rows = read_csv(Job(agent, seed).directory(out) / "episodes.csv")
        if rows:
            per_seed.append(rows)
    if not per_seed:
        return None
    last = max(int(as_number(r["step"])) for rows in per_seed for r in rows)
    edges = np.arange(0, last + window, window)
    interventions = np.full((len(per_seed), len(edges) - 1), np.nan)
    violations = np.full_like(interventions, np.nan)
    for i, rows in enumerate(per_seed):
        step = np.array([as_number(r["step"]) for r in rows])
        bins = np.digitize(step, edges) - 1
        for b in range(len(edges) - 1):
            inside = [r for r, k in zip(rows, bins, strict=True) if k == b]
            rates = per_km(inside) if inside else None
            if rates is not None and rates["distance_m"] > 0:
                interventions[i, b] = rates["interventions_per_km"]
                violations[i, b] = rates["violations_per_km"]
    return edges[1:], interventions, violations


def _band(ax: Any, x: np.ndarray, values: np.ndarray, agent: str, color: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # windows without an episode are NaN
        mean, low, high = np.nanmean(values, 0), np.nanmin(values, 0), np.nanmax(values, 0)
    ax.plot(x, mean, label=agent_label(agent), color=color)
    ax.fill_between(x, low, high, alpha=0.2, color=color, linewidth=0)


BASELINE_STYLES = {"random": ":", "saferandom": "--", "classical": "-."}  # grey lines, told apart


def plot_figures(config: Table1Config, out: Path, window: int = 5_000) -> None:
    """fig4.png (evaluation ECP and AATS versus steps), fig8.png and fig9.png (training
    interventions/km and violations/km per ``window`` steps); mean over seeds, min-max band;
    agents without learning as dashed lines at their table values."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    learners = [a for a in config.agents if agent_preset(a) is not None]
    baselines = [a for a in config.agents if agent_preset(a) is None]
    colors = {a: f"C{i}" for i, a in enumerate(learners)}  # one colour per agent in every figure
    results = [
        finished_result(Job(agent, seed), out, config.last_evaluations)
        for agent in config.agents
        for seed in _finished_seeds(out, agent, config.seeds)
    ]
    table = {r["key"]: r for r in summarise(config, results)}

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, (key, label) in zip(
        axes, (("ECP", "episode completion (%)"), ("AATS", "speed (km/h)")), strict=True
    ):
        for agent in learners:
            curves = _learner_curves(out, agent, config.seeds, key)
            if curves is not None:
                _band(ax, curves[0], curves[1], agent, colors[agent])
        for agent in baselines:
            if agent in table and np.isfinite(table[agent][f"{key}_mean"]):
                ax.axhline(
                    table[agent][f"{key}_mean"],
                    linestyle=BASELINE_STYLES[agent.partition("@")[0]],
                    color="0.35",
                    linewidth=1,
                    label=agent_label(agent),
                )
        ax.set_xlabel("training steps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=7)
    fig.suptitle("Fig. 4: evaluation every 5,000 steps (1 lap from the start line, deterministic)")
    fig.tight_layout()
    _save(fig, out / "fig4.png")

    for name, index, label in (("fig8.png", 1, "interventions / km"), ("fig9.png", 2, "violations / km")):
        fig, ax = plt.subplots(figsize=(6, 4))
        for agent in learners:
            rates = _window_rates(out, agent, config.seeds, window)
            if rates is not None and (index == 2 or agent_preset(agent) != "sac"):  # SAC never intervenes
                _band(ax, rates[0], rates[index], agent, colors[agent])
        ax.set_xlabel("training steps")
        ax.set_ylabel(f"{label} (training, per {window:,} steps)")
        # rates span orders of magnitude between agents (0.01 to 100 per km): linear to 0.1, log above
        ax.set_yscale("symlog", linthresh=0.1)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "no learner in this experiment", ha="center", transform=ax.transAxes)
        fig.tight_layout()
        _save(fig, out / name)
    plot_critic_gap(config, out)


def _gap_by_bin(out: Path, agent: str, seeds: int, by: str, after: int) -> dict[str, list[float]]:
    """Per bin of ``by`` (speed or l), each finished seed's count-weighted mean V_S - V_HJ over the
    rows of its ``critic_gap.csv`` logged after step ``after``."""
    per_bin: dict[str, list[float]] = {}
    for seed in _finished_seeds(out, agent, seeds):
        rows = [
            r
            for r in read_csv(Job(agent, seed).directory(out) / "critic_gap.csv")
            if r["by"] == by and as_number(r["step"]) > after
        ]
        for label in dict.fromkeys(r["bin"] for r in rows):
            mine = [r for r in rows if r["bin"] == label]
            counts = np.array([as_number(r["count"]) for r in mine])
            means = np.array([as_number(r["gap_mean"]) for r in mine])
            per_bin.setdefault(label, []).append(float(np.sum(counts * means) / np.sum(counts)))
    return per_bin


def plot_critic_gap(config: Table1Config, out: Path) -> bool:
    """critic_gap.png: the learned safety value minus the HJ one at the visited states, binned by
    speed and by distance to the edge, over each run's second half (mean over seeds, min-max
    bars); below zero the learned value is the more conservative. False where no run logged it."""
    from hjspar.training.diagnostics import L_EDGES, SPEED_EDGES, bin_label

    learners = [a for a in config.agents if agent_preset(a) is not None]
    gaps = {
        by: {a: _gap_by_bin(out, a, config.seeds, by, config.steps // 2) for a in learners}
        for by in ("speed", "l")
    }
    if not any(gaps["speed"].values()):
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, by, edges, xlabel in (
        (axes[0], "speed", SPEED_EDGES, "speed (m/s)"),
        (axes[1], "l", L_EDGES, "distance to the track edge l(x) (m)"),
    ):
        labels = [bin_label(lo, hi) for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
        shown = [a for a in learners if gaps[by][a]]
        for i, agent in enumerate(shown):
            x = [k for k, label in enumerate(labels) if label in gaps[by][agent]]
            seeds = [np.array(gaps[by][agent][labels[k]]) for k in x]
            mean = np.array([v.mean() for v in seeds])
            low, high = mean - [v.min() for v in seeds], [v.max() for v in seeds] - mean
            offset = (i - (len(shown) - 1) / 2) * 0.8 / max(len(shown), 1)
            ax.errorbar(
                np.array(x) + offset,
                mean,
                yerr=[low, high],
                fmt="o-",
                ms=3,
                capsize=2,
                label=agent_label(agent),
                color=f"C{learners.index(agent)}",
            )
        ax.axhline(0.0, color="0.3", linewidth=0.8)
        ax.set_xticks(range(len(labels)), labels)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("V_S - V_HJ (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("learned minus HJ safety value at the visited states, second half of training")
    fig.tight_layout()
    _save(fig, out / "critic_gap.png")
    return True


def _save(fig: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    with atomic_write(path) as f:
        fig.savefig(f, format="png", dpi=120)
    plt.close(fig)
