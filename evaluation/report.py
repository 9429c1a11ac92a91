"""Batch reports: ``report.json`` (every number), ``report.md`` (Table 1 and more) and plots.

``render(report_json)`` redraws the markdown and figures from the JSON alone, without
re-running anything.
"""

from __future__ import annotations

import json
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from evaluation.plots import draw_all

__all__ = ["load_report", "rejudge", "render", "write_report"]

REPORT_JSON = "report.json"
REPORT_MD = "report.md"
CONTROLLER_ORDER = ("random", "smooth", "master")


def _pct(cell: dict | None) -> str:
    if cell is None:
        return "—"
    low, high = cell["wilson95_pct"]
    flag = " ⚠" if cell["unreliable"] else ""
    return f"{cell['success_pct']:.1f} [{low:.0f}, {high:.0f}]{flag}"


def _paper(cell: dict | None) -> str:
    return "—" if cell is None or cell["paper_pct"] is None else f"{cell['paper_pct']:g}"


def markdown(document: dict[str, Any]) -> str:
    """The report as markdown: Table 1 beside the paper, purity, diversity, smoothness."""
    lines = ["# Transition report", ""]
    lines += [f"- created: {document['created']}",
              f"- run time (training and trials, before figures): "
              f"{document.get('wall_seconds', float('nan')):.1f} s",
              f"- executor: {document.get('executor', '?')}"]
    for note in document.get("notes", []):
        lines.append(f"- note: {note}")
    lines += ["", "## Table 1: transition success % [Wilson 95%] (paper's value in brackets)", "",
              "| env | DIAYN random | smooth | master | LTS random | smooth | master | trials/cell |",
              "|---|---|---|---|---|---|---|---|"]
    for env, report in document["envs"].items():
        cells = {(c["algorithm"], c["controller"]): c for c in report["cells"]}
        row = [env]
        for alg in ("diayn", "lts"):
            for controller in CONTROLLER_ORDER:
                cell = cells.get((alg, controller))
                row.append(f"{_pct(cell)} ({_paper(cell)})")
        trials = sorted({c["trials"] for c in report["cells"]})
        row.append(", ".join(str(t) for t in trials))
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "⚠: judge purity below 0.9 for that library; the cell is unreliable.", ""]
    lines += ["## Judge, diversity, smoothness", "",
              "| env | library | judge purity | between-skill var | within-skill var | "
              "largest relative jump (Fig. 5) | mean final q(target) random/smooth/master |",
              "|---|---|---|---|---|---|---|"]
    for env, report in document["envs"].items():
        for alg, lib in report["libraries"].items():
            div = report["diversity"][alg]
            posts = {c["controller"]: c["mean_final_target_posterior"] for c in report["cells"]
                     if c["algorithm"] == alg}
            post = " / ".join(f"{posts[c]:.2f}" if c in posts else "—" for c in CONTROLLER_ORDER)
            lines.append(
                f"| {env} | {lib['name']}@{lib['version']} ({lib['training_steps']} steps) | "
                f"{report['judge_purity'][alg]:.3f} | {div['between_skill_variance']:.4g} | "
                f"{div['within_skill_variance']:.4g} | {report['smoothness'][alg]:.3f} | "
                f"{post} |")
    lines += ["", "## Figures", ""]
    for env in document["envs"]:
        for name in document.get("figures", {}).get(env, []):
            lines.append(f"![{env} {name}]({name})")
    lines.append("")
    return "\n".join(lines)


def write_report(envs: dict[str, dict], out_dir: str | Path, notes: list[str] | None = None,
                 extra: dict[str, Any] | None = None) -> Path:
    """Write report.json, report.md and every figure for the env reports into ``out_dir``."""
    from skilllib.provenance import package_versions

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
        raise ValueError(f"cannot read report {path}: {err}") from None
    if not isinstance(document, dict) or "envs" not in document:
        raise ValueError(f"{path} is not a skilllib report (no 'envs')")
    return document


def rejudge(document: dict[str, Any], random_state: int = 0) -> dict[str, Any]:
    """Label every stored record again from the stored references, and recompute the cells."""
    from evaluation.evaluate import judge_records, summarise_cells

    for env, report in document["envs"].items():
        purity = judge_records(report["records"], report["references"], report["n_skills"],
                               random_state)
        report["judge_purity"] = purity
        report["cells"] = summarise_cells(report["records"], purity, env)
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
