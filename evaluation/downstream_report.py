"""The downstream benchmark's report: ``report.json``, ``report.md`` and figures, from the
results of its (task, method, seed) jobs.

A job result is ``{"task", "method", "seed", "budget_steps", "pretrain_steps", "skills",
"trained_steps", "wall_seconds", "curve": [{"steps", "success", "return"}, ...]}``; a master
trains whole PPO rollouts, so its ``trained_steps`` may fall short of the budget by less than
one rollout (512 decisions), never over it. ``report.json`` holds
``"tasks"`` → task id → ``"methods"`` → method → ``"success"`` and ``"return"`` (per seed at
the budget), ``"curve"`` (``{"steps": [...], "success": [[per seed] per checkpoint]}``),
``"steps_to_80"`` (per seed, the first checkpoint at which held-out success reached 0.8, None
if none did), ``"budget_steps"``, ``"pretrain_steps"``; and ``"coverage"`` → library version →
what it holds for the task (``meta.downstream.primitive_coverage``: each primitive held alone,
its share of successful segments per target, the best primitive's per target).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["COVERED", "SUCCESS_BAR", "build_report", "expectations", "jobs_seconds",
           "read_job_rows", "sac_past_budget", "short_name", "write_downstream_report"]

SUCCESS_BAR = 0.8
COVERED = 0.5  # a target is covered when some primitive alone succeeds on this share of them
# Student's t, two-sided 95 %, by degrees of freedom (seeds - 1)
_T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
        9: 2.262}


def interval95(values: list[float]) -> tuple[float, float]:
    """Student-t 95 % interval of the mean over seeds (the mean itself for one seed),
    clipped to [0, 1]."""
    v = np.asarray(values, dtype=np.float64)
    if len(v) < 2:
        return float(v.mean()), float(v.mean())
    half = _T95.get(len(v) - 1, 1.96) * v.std(ddof=1) / math.sqrt(len(v))
    return max(0.0, float(v.mean() - half)), min(1.0, float(v.mean() + half))


def _steps_to(curve: list[dict], bar: float) -> int | None:
    return next((p["steps"] for p in curve if p["success"] >= bar), None)


def build_report(results: list[dict], meta: dict[str, Any],
                 coverage: list[dict] | None = None) -> dict[str, Any]:
    """The report document from every job's result and the libraries' coverage (see the
    module docstring)."""
    tasks: dict[str, Any] = {}
    for r in sorted(results, key=lambda r: (r["task"], r["method"], r["seed"])):
        task = tasks.setdefault(r["task"], {"budget_steps": r["budget_steps"], "methods": {}})
        m = task["methods"].setdefault(r["method"], {
            "seeds": [], "success": [], "return": [], "steps_to_80": [], "wall_seconds": [],
            "trained_steps": [],
            "skills": [], "budget_steps": r["budget_steps"],
            "pretrain_steps": r["pretrain_steps"], "curve": {"steps": [], "success": []}})
        at_budget = next(p for p in r["curve"] if p["steps"] == r["budget_steps"])
        m["seeds"].append(r["seed"])
        m["success"].append(at_budget["success"])
        m["return"].append(at_budget["return"])
        m["steps_to_80"].append(_steps_to(r["curve"], SUCCESS_BAR))
        m["wall_seconds"].append(r["wall_seconds"])
        m["trained_steps"].append(r["trained_steps"])
        m["skills"].append(r["skills"])
        steps = [p["steps"] for p in r["curve"]]
        if not m["curve"]["steps"]:
            m["curve"]["steps"] = steps
            m["curve"]["success"] = [[] for _ in steps]
        for row, point in zip(m["curve"]["success"], r["curve"]):
            row.append(point["success"])
    for task_id, task in tasks.items():
        for m in task["methods"].values():
            m["success_mean"] = float(np.mean(m["success"]))
            m["success_interval95"] = list(interval95(m["success"]))
        used = {ref for m in task["methods"].values() for ref in m["skills"] if ref}
        family = re.sub(r"Sparse(-v\d+)$", r"\1", task_id)  # a sparse task: its dense twin's rules
        held = {c["skills"]: {k: v for k, v in c.items() if k not in ("task", "skills")}
                for c in coverage or () if c["task"] == family and c["skills"] in used}
        if held:
            task["coverage"] = dict(sorted(held.items()))
    return {**meta, "tasks": tasks}


def covered(entry: dict) -> list[str]:
    """The targets some primitive of a library performs alone (best share ≥ ``COVERED``)."""
    return [label for label, best in zip(entry["labels"], entry["best"])
            if best is not None and best >= COVERED]


def _best(methods: dict, prefix: str) -> tuple[str | None, dict | None]:
    named = {k: v for k, v in methods.items() if k.startswith(prefix)}
    if not named:
        return None, None
    name = max(named, key=lambda k: named[k]["success_mean"])
    return name, named[name]


def _median_steps(m: dict) -> float:
    steps = [s if s is not None else math.inf for s in m["steps_to_80"]]
    return float(np.median(steps))


def expectations(report: dict) -> list[str]:
    """The benchmark's questions answered from its numbers (misses stated as misses)."""
    lines = []
    for task_id, task in report["tasks"].items():
        methods = task["methods"]
        lts_name, lts = _best(methods, "lts-")
        diayn_name, diayn = _best(methods, "diayn-")
        sac = methods.get("sac")
        if lts is None:
            continue
        head = f"- `{task_id}`:"
        if sac is not None and math.isinf(_median_steps(lts)) and math.isinf(
                _median_steps(sac)):
            lines.append(f"{head} neither the best LTS master `{lts_name}` nor SAC from "
                         f"scratch reaches {SUCCESS_BAR:.0%} (median over seeds); at the "
                         f"budget {lts['success_mean']:.2f} against SAC's "
                         f"{sac['success_mean']:.2f} "
                         f"({lts['success_mean'] - sac['success_mean']:+.2f})")
        elif sac is not None:
            a, b = _median_steps(lts), _median_steps(sac)
            faster = not math.isinf(a) and a <= b / 2
            lines.append(f"{head} best LTS master `{lts_name}` reaches {SUCCESS_BAR:.0%} at "
                         f"{_fmt_steps(a)} (median over seeds), SAC from scratch at "
                         f"{_fmt_steps(b)}: {'at most half' if faster else 'not half'} the "
                         f"env steps ({'met' if faster else 'missed'}); at the budget "
                         f"{lts['success_mean']:.2f} against SAC's {sac['success_mean']:.2f} "
                         f"({lts['success_mean'] - sac['success_mean']:+.2f})")
        last = sac_past_budget(task)
        if last:
            final = float(np.mean(sac["curve"]["success"][sac["curve"]["steps"].index(last)]))
            caught = final >= lts["success_mean"]
            lines.append(f"{head} SAC from scratch at {last / task['budget_steps']:g}× the "
                         f"budget ({_fmt_steps(last)}): {final:.2f} against the best LTS "
                         f"master's {lts['success_mean']:.2f} at 1× "
                         f"({'caught up' if caught else 'not caught up'})")
        if diayn is not None:
            ok = lts["success_mean"] >= diayn["success_mean"]
            lines.append(f"{head} best LTS master {lts['success_mean']:.2f} vs best DIAYN "
                         f"master `{diayn_name}` {diayn['success_mean']:.2f} "
                         f"({'met' if ok else 'missed'}: LTS ≥ DIAYN)")
        for algorithm in ("lts", "diayn"):
            held = {ref: c for ref, c in task.get("coverage", {}).items()
                    if ref.split("@")[0].endswith(f"/{algorithm}")}
            if held:
                n = len(next(iter(held.values()))["labels"])
                counts = ", ".join(f"{len(covered(c))}" for c in held.values())
                lines.append(f"{head} targets a {algorithm.upper()} primitive performs alone "
                             f"(≥ {COVERED:.0%} of its segments), of {n}: {counts} (per "
                             f"library: {', '.join(held)})")
        if "lts-latent" in methods and "lts-select" in methods:
            a, b = methods["lts-latent"]["success_mean"], methods["lts-select"]["success_mean"]
            lines.append(f"{head} `lts-latent` {a:.2f} vs `lts-select` {b:.2f} "
                         f"({'met' if a >= b else 'missed'}: transitional skills ≥ primitives "
                         f"alone)")
    return lines


def _fmt_steps(steps: float | None) -> str:
    if steps is None or math.isinf(steps):
        return "never"
    return f"{steps / 1000:g}k"


def markdown(report: dict) -> str:
    lines = ["# Downstream tasks: a skill library against learning from scratch", "",
             f"- created: {report.get('created', '?')}; this run's time "
             f"{report.get('wall_seconds', 0):.0f} s (jobs reused or joined from earlier runs "
             f"cost it nothing), every job's own wall time summed {jobs_seconds(report):.0f} s;"
             f" seeds {report.get('seeds')}; {report.get('eval_episodes')} held-out episodes "
             f"per checkpoint (seeds disjoint from training); masters decide every "
             f"{report.get('hold')} base steps" + _extended(report) + (
                 "; --quick (one seed, a quarter of the budgets)" if report.get("quick") else ""),
             ""]
    for task_id, task in report["tasks"].items():
        lines += [f"## {task_id}", "", f"Budget: {task['budget_steps']} base env steps per "
                  f"method.", "",
                  "| method | library pretraining steps | trained steps | success at budget "
                  "[95% CI] | per seed | return | steps to 80% (per seed) | wall s a seed | " +
                  " | ".join(f"@{s / 1000:g}k" for s in _all_steps(task)) + " |",
                  "|---|---|---|---|---|---|---|---|" + "---|" * len(_all_steps(task))]
        for name, m in task["methods"].items():
            low, high = m["success_interval95"]
            curve = dict(zip(m["curve"]["steps"], m["curve"]["success"]))
            cells = [f"{np.mean(curve[s]):.2f}" if s in curve else "" for s in _all_steps(task)]
            lines.append(
                f"| {name} | {m['pretrain_steps'] or '—'} | "
                f"{max(m['trained_steps'])} | "
                f"{m['success_mean']:.2f} "
                f"[{low:.2f}, {high:.2f}] | {', '.join(f'{v:.2f}' for v in m['success'])} | "
                f"{np.mean(m['return']):.1f} | "
                f"{', '.join(_fmt_steps(s) for s in m['steps_to_80'])} | "
                f"{np.mean(m['wall_seconds']):.0f} | " + " | ".join(cells)
                + " |")
        if task.get("coverage"):
            first = next(iter(task["coverage"].values()))
            lines += ["", "Each library's primitives held alone (a master that never switches): "
                      "the best primitive's share of successful segments per target, over "
                      f"{first.get('episodes', '?')} held-out episodes:", "",
                      "| library | " + " | ".join(first["labels"]) + " |",
                      "|---|" + "---|" * len(first["labels"])]
            for ref, c in task["coverage"].items():
                lines.append(f"| {ref} | " + " | ".join(
                    "—" if b is None else f"{b:.2f}" for b in c["best"]) + " |")
        lines += ["", f"![learning curves]({_curve_file(task_id)})", ""]
    lines += ["## What the numbers say", "", *expectations(report), "",
              "![final success](final_success.png)", ""]
    return "\n".join(lines)


def sac_past_budget(task: dict) -> int:
    """The base env steps of SAC's last checkpoint where it trained on past the task's budget
    (``--sac-extend``), else 0."""
    sac = task["methods"].get("sac")
    last = max(sac["curve"]["steps"], default=0) if sac is not None else 0
    return last if last > task["budget_steps"] else 0


def _extended(report: dict) -> str:
    """Where SAC trained on past the budget, as the header says."""
    out = [f"{short_name(task_id)} {sac_past_budget(task) / task['budget_steps']:g}×"
           for task_id, task in report["tasks"].items() if sac_past_budget(task)]
    return ("; SAC from scratch trained on past the budget: " + ", ".join(out)) if out else ""


def short_name(task_id: str) -> str:
    """``skilllib/CartPolePositionSchedule-v0`` -> ``CartPolePositionSchedule`` (a user's
    ``my_pkg.tasks:MyTask-v0`` -> ``MyTask``)."""
    return re.sub(r"-v0$", "", task_id.rpartition(":")[2].split("/")[-1])  # -v1 kept


def jobs_seconds(report: dict) -> float:
    """Every job's own wall time, summed (a job reused or joined counts what it cost then)."""
    return float(sum(sum(m["wall_seconds"]) for task in report["tasks"].values()
                     for m in task["methods"].values()))


def _all_steps(task: dict) -> list[int]:
    return sorted({s for m in task["methods"].values() for s in m["curve"]["steps"]})


def _curve_file(task_id: str) -> str:
    return "curves_" + short_name(task_id) + ".png"


def draw_figures(report: dict, out: Path) -> list[str]:
    """Learning curves per task (mean over seeds, the seeds' range shaded) and a bar chart of
    the success at the budget with 95 % intervals; returns the file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    for task_id, task in report["tasks"].items():
        fig, ax = plt.subplots(figsize=(6.4, 4))
        for name, m in task["methods"].items():
            steps = np.asarray(m["curve"]["steps"]) / 1000
            values = np.asarray(m["curve"]["success"], dtype=np.float64)
            ax.plot(steps, values.mean(axis=1), marker="o", label=name)
            ax.fill_between(steps, values.min(axis=1), values.max(axis=1), alpha=0.15)
        ax.axvline(task["budget_steps"] / 1000, color="grey", lw=0.8, ls=":")
        ax.set(xlabel="base env steps (thousands)", ylabel="held-out success", ylim=(-0.02, 1.02),
               title=task_id)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / _curve_file(task_id), dpi=110)
        plt.close(fig)
        files.append(_curve_file(task_id))
    tasks = list(report["tasks"])
    methods = sorted({m for t in report["tasks"].values() for m in t["methods"]})
    fig, ax = plt.subplots(figsize=(max(6.4, 1.3 * len(tasks)), 4))
    width = 0.8 / max(1, len(methods))
    for k, name in enumerate(methods):
        xs, ys, errs = [], [], [[], []]
        for t, task_id in enumerate(tasks):
            m = report["tasks"][task_id]["methods"].get(name)
            if m is None:
                continue
            low, high = m["success_interval95"]
            xs.append(t + (k - (len(methods) - 1) / 2) * width)
            ys.append(m["success_mean"])
            errs[0].append(m["success_mean"] - low)
            errs[1].append(high - m["success_mean"])
        ax.bar(xs, ys, width, yerr=errs, capsize=2, label=name)
    ax.set_xticks(range(len(tasks)))
    ax.set_xticklabels([short_name(t) for t in tasks], rotation=20,
                       ha="right", fontsize=7)
    ax.set(ylabel="held-out success at the budget", ylim=(0, 1.05))
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "final_success.png", dpi=110)
    plt.close(fig)
    return [*files, "final_success.png"]


def write_downstream_report(report: dict, out_dir: str | Path) -> Path:
    """Write report.json, report.md and the figures into ``out_dir``; returns report.md."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json.dumps(report, indent=1, sort_keys=True) + "\n")
    draw_figures(report, out)
    (out / "report.md").write_text(markdown(report))
    return out / "report.md"


def read_job_rows(path: str | Path, wanted) -> list[dict[str, Any]]:
    """The per-seed results of an earlier report.json, as job results, for the (task, method)
    pairs ``wanted(task, method)`` accepts (the report keeps the return at the budget only)."""
    from skilllib.errors import InvalidInputError

    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"{str(path)!r}: no such report.json")
    try:
        tasks = json.loads(path.read_text())["tasks"]
    except (json.JSONDecodeError, KeyError, TypeError):
        raise InvalidInputError(f"{str(path)!r}: not a downstream report.json") from None
    rows = []
    for task_id, task in tasks.items():
        for method, m in task["methods"].items():
            if not wanted(task_id, method):
                continue
            for s, seed in enumerate(m["seeds"]):
                rows.append({
                    "task": task_id, "method": method, "seed": seed,
                    "budget_steps": m["budget_steps"], "pretrain_steps": m["pretrain_steps"],
                    "skills": m["skills"][s], "trained_steps": m["trained_steps"][s],
                    "wall_seconds": m["wall_seconds"][s],
                    "curve": [{"steps": st, "success": row[s],
                               "return": m["return"][s] if st == m["budget_steps"] else None}
                              for st, row in zip(m["curve"]["steps"], m["curve"]["success"])]})
    return rows
