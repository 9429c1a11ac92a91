"""Batch reports: ``report.json`` (every number), ``report.md`` (Table 1 and more) and plots.

``render(report_json)`` redraws the markdown and figures from the JSON alone, without
re-running anything.
"""

from __future__ import annotations

import json
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from evaluation.paper import PAPER_TABLE1
from evaluation.plots import draw_all
from skilllib.errors import InvalidInputError

__all__ = ["load_report", "rejudge", "render", "table1_lines", "write_report"]

REPORT_JSON = "report.json"
REPORT_MD = "report.md"
CONTROLLER_ORDER = ("random", "smooth", "master")


def _pct(cell: dict | None) -> str:
    if cell is None:
        return "—"
    low, high = cell["wilson95_pct"]
    flag = " ⚠" if cell["unreliable"] else ""
    seeds = ""
    if len(cell.get("per_library_pct", {})) > 1:
        lo, hi = cell["per_library_range_pct"]
        seeds = f" seeds {lo:.0f}–{hi:.0f}"
    return f"{cell['success_pct']:.1f} [{low:.0f}, {high:.0f}]{seeds}{flag}"


def _table_rows(document: dict[str, Any], key: str = "cells", judge: str | None = None
                ) -> list[str]:
    rows = []
    for env, report in document["envs"].items():
        source = report[key] if judge is None else report.get(key, {}).get(judge)
        if source is None:
            continue
        cells = {(c["algorithm"], c["controller"]): c for c in source}
        label = env if env in PAPER_TABLE1 else f"{env} (beyond the paper)"
        row = [label if judge is None else f"{label} ({judge} judge)"]
        for alg in ("diayn", "lts"):
            for controller in CONTROLLER_ORDER:
                cell = cells.get((alg, controller))
                row.append(f"{_pct(cell)} ({_paper(cell)})")
        trials = sorted({c["trials"] for c in source})
        row.append(", ".join(str(t) for t in trials))
        rows.append("| " + " | ".join(row) + " |")
    return rows


def _protocol(document: dict[str, Any]) -> list[str]:
    """The protocol's numbers, from the first env's TrialConfig."""
    report = next(iter(document["envs"].values()), None)
    if report is None:
        return []
    c = report["config"]
    return [f"- protocol: warmup {c['warmup']} steps of ω_i, then {c['horizon']} steps under the "
            f"controller (a decision every {c['hold']}); the last {c['window']} steps are judged "
            f"as {c['sub_windows']} sub-windows of {c['window'] // c['sub_windows']} steps, every "
            f"one of which must be labelled j; an episode that terminates early fails; judge: "
            f"{report.get('judge', 'inductive')}, references {c['reference_episodes']} episodes "
            f"per primitive, K = {c['K']}"]


def _paper(cell: dict | None) -> str:
    return "—" if cell is None or cell["paper_pct"] is None else f"{cell['paper_pct']:g}"


def table1_lines(document: dict[str, Any]) -> list[str]:
    """Table 1 as markdown lines: every env's cells (success % with the Wilson 95% interval,
    the per-seed range when pooled) beside the paper's values, and the footnote."""
    return ["| env | DIAYN random | smooth | master | LTS random | smooth | master | trials/cell |",
            "|---|---|---|---|---|---|---|---|", *_table_rows(document),
            "", "⚠: judge purity below 0.9 for a library of the cell; the cell is unreliable. "
            "With several seeds, a cell pools their trials and shows the per-seed range.", ""]


def markdown(document: dict[str, Any]) -> str:
    """The report as markdown: Table 1 beside the paper, purity, diversity, smoothness."""
    lines = ["# Transition report", ""]
    lines += [f"- created: {document['created']}",
              f"- run time (training and trials, before figures): "
              f"{document.get('wall_seconds', float('nan')):.1f} s",
              f"- executor: {document.get('executor', '?')}"]
    lines += _protocol(document)
    for note in document.get("notes", []):
        lines.append(f"- note: {note}")
    lines += ["", "## Table 1: transition success % [Wilson 95%] (paper's value in brackets)", ""]
    lines += table1_lines(document)
    ablation = [row for judge in ("transductive", "inductive")
                for row in _table_rows(document, "ablation_cells", judge)]
    if ablation:
        lines += ["### Ablation: the other judge on the same trials", "",
                  "| env | DIAYN random | smooth | master | LTS random | smooth | master | "
                  "trials/cell |", "|---|---|---|---|---|---|---|---|", *ablation, ""]
    lines += ["### Judged sub-windows labelled \"no skill\" % / trials terminated early %", "",
              "| env | DIAYN random | smooth | master | LTS random | smooth | master |",
              "|---|---|---|---|---|---|---|"]
    for env, report in document["envs"].items():
        cells = {(c["algorithm"], c["controller"]): c for c in report["cells"]}
        row = [env]
        for alg in ("diayn", "lts"):
            for controller in CONTROLLER_ORDER:
                cell = cells.get((alg, controller))
                row.append("—" if cell is None else
                           f"{cell['no_skill_pct']:.0f} / {cell['terminated_pct']:.0f}")
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines += ["## Judge, diversity, smoothness", "",
              "| env | library | judge purity (references alone) | between-skill var | "
              "within-skill var | share calibration error / largest jump | "
              "mean final q(target) random/smooth/master |",
              "|---|---|---|---|---|---|---|"]
    for env, report in document["envs"].items():
        for alg, lib in report["libraries"].items():
            div = report["diversity"][alg]
            posts = {c["controller"]: c["mean_final_target_posterior"] for c in report["cells"]
                     if c["algorithm"] == alg}
            post = " / ".join(f"{posts[c]:.2f}" if c in posts else "—" for c in CONTROLLER_ORDER)
            versions = lib.get("versions", [lib["version"]])
            name = lib["name"]
            purity = ", ".join(f"{report['judge_purity'][f'{name}@{v}']:.3f}" for v in versions)
            share = report.get("transition_shares", {}).get(alg)
            share_text = "—" if share is None else (
                f"{share['calibration_error']:.3f} / {share['largest_jump']:.3f}")
            lines.append(
                f"| {env} | {lib['name']}@{','.join(map(str, versions))} "
                f"({lib['training_steps']} steps) | {purity} | "
                f"{div['between_skill_variance']:.4g} | {div['within_skill_variance']:.4g} | "
                f"{share_text} | {post} |")
    lines += ["", "## Figures", ""]
    for env in document["envs"]:
        for name in document.get("figures", {}).get(env, []):
            lines.append(f"![{env} {name}]({name})")
    lines.append("")
    return "\n".join(lines)


def write_report(envs: dict[str, dict], out_dir: str | Path, notes: list[str] | None = None,
                 extra: dict[str, Any] | None = None) -> Path:
    """Write report.json, report.md and every figure for the env reports into ``out_dir``."""
    from skilllib.store.provenance import package_versions

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    document = {
        "schema_version": 1,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "package_versions": package_versions(),
        "notes": list(notes or []),
        **(extra or {}),
        "envs": envs,
    }
    document["executor"] = next(iter(envs.values()))["executor"] if envs else None
    tmp = out / (REPORT_JSON + ".tmp")
    tmp.write_text(json.dumps(document))
    tmp.replace(out / REPORT_JSON)
    render(out / REPORT_JSON, out)
    return out


def load_report(path: str | Path) -> dict[str, Any]:
    """Read a report.json, checking that it is one."""
    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise InvalidInputError(f"cannot read report {path}: {err}") from None
    if not isinstance(document, dict) or "envs" not in document:
        raise InvalidInputError(f"{path} is not a skilllib report (no 'envs')")
    return document


def rejudge(document: dict[str, Any], random_state: int = 0) -> dict[str, Any]:
    """Label every stored record again from the stored references, and recompute the cells
    (and the other judge's ablation cells) with the report's judge."""
    from evaluation.evaluate import ablation_cells, judged_cells

    for env, report in document["envs"].items():
        judge = report.get("judge", "inductive")
        other = "transductive" if judge == "inductive" else "inductive"
        args = (report["records"], report["references"], report["n_skills"], env)
        report["ablation_cells"] = {other: ablation_cells(*args, other, random_state)}
        report["cells"], report["judge_purity"] = judged_cells(*args, random_state, judge)
    return document


def render(report_json: str | Path, out_dir: str | Path | None = None,
           rejudge_seed: int | None = None) -> Path:
    """Redraw report.md and the figures from report.json alone.

    With ``rejudge_seed`` the stored ending segments are first judged again (a new clustering
    seed, no trials re-run) and the updated report.json is written beside the markdown.
    """
    document = load_report(report_json)
    out = Path(out_dir) if out_dir is not None else Path(report_json).parent
    out.mkdir(parents=True, exist_ok=True)
    if rejudge_seed is not None:
        rejudge(document, rejudge_seed)
        (out / REPORT_JSON).write_text(json.dumps(document))
    document["figures"] = {env: draw_all(report, out, prefix=f"{env}_")
                           for env, report in document["envs"].items()}
    (out / REPORT_MD).write_text(markdown(document))
    return out / REPORT_MD
