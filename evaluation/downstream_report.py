"""The downstream benchmark's report: ``report.json``, ``report.md`` and figures, from the
results of its (task, method, seed) jobs.

A job result is ``{"task", "method", "seed", "budget_steps", "pretrain_steps", "skills",
"learner", "trained_steps", "wall_seconds", "validation", "curve": [{"steps", "success",
"return", "episode_success"}, ...]}``; a PPO master trains whole rollouts, so its
``trained_steps`` may fall short of the budget by less than one rollout, never over it; a
baseline (``LIB-random``, ``LIB-best-primitive``, ``LIB-oracle``) has one point, at the budget,
and trains nothing. ``report.json`` holds ``"tasks"`` → task id → ``"methods"`` → method →
``"success"`` and ``"return"`` (per seed at the budget), ``"episode_success"`` (per seed, each
held-out episode's), ``"validation_success"`` (per seed, a master's), ``"success_mean"``,
``"success_interval95"``, ``"iqm"`` and ``"iqm_interval95"`` (over seeds × episodes, rliable's
stratified bootstrap: :mod:`evaluation.downstream_stats`), ``"curve"`` (``{"steps": [...],
"success": [[per seed] per checkpoint]}``), ``"steps_to_80"`` (per seed, the first checkpoint
at which held-out success reached 0.8, None if none did; 0 for a baseline that meets it, as it
trains nothing), ``"budget_steps"``, ``"pretrain_steps"``, for SAC trained on past the budget
``"episode_success_past_budget"`` (``{"steps", "success": [[per seed, each held-out episode's]
per checkpoint]}``), and for a master trained on past the budget because it was still rising
there (a job result with ``"past_budget": true``: ``export.benchmark.plan_past_budget``)
``"past_budget"`` (``{"steps", "seeds", "success": [[per seed] per checkpoint],
"success_mean", "trained_steps", "wall_seconds"}``; the figures at the budget stay the budget
run's); per task ``"best"`` (library → its master chosen on validation episodes),
``"comparisons"`` (the paired comparisons with their probability of improvement and verdict;
a best master against SAC trained to its whole cost, the library's pretraining plus the
budget, has ``"b": "sac@STEPS"`` and ``"b_steps"``), ``"shortcuts"`` (the scripted shortcuts'
success and the bar) and ``"coverage"`` → library version → what it holds for the task
(``meta.downstream.primitive_coverage``: each primitive held alone, its share of successful
segments per target, the best primitive's per target).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.downstream_figures import curve_file, draw_figures, short_name
from skilllib.downstream.names import success_twin

__all__ = ["COVERED", "STILL_RISING", "SUCCESS_BAR", "build_report", "expectations",
           "jobs_seconds", "read_job_rows", "sac_past_budget", "short_name",
           "write_downstream_report"]

SUCCESS_BAR = 0.8
COVERED = 0.5  # a target is covered when some primitive alone succeeds on this share of them
#: a master method whose mean success over the seeds rose by at least this much over the second
#: half of its budget (the checkpoint at half the budget → the budget) is still rising there
#: (``export.benchmark.plan_past_budget`` trains it on past the budget)
STILL_RISING = 0.05


def _steps_to(curve: list[dict], bar: float) -> int | None:
    return next((p["steps"] for p in curve if p["success"] >= bar), None)


def build_report(results: list[dict], meta: dict[str, Any],
                 coverage: list[dict] | None = None,
                 shortcuts: list[dict] | None = None) -> dict[str, Any]:
    """The report document from every job's result, the libraries' coverage and the tasks'
    shortcuts (see the module docstring)."""
    from evaluation.downstream_stats import analyse

    tasks: dict[str, Any] = {}
    past = [r for r in results if r.get("past_budget")]
    results = [r for r in results if not r.get("past_budget")]
    for r in sorted(results, key=lambda r: (r["task"], r["method"], r["seed"])):
        task = tasks.setdefault(r["task"], {"budget_steps": r["budget_steps"], "methods": {}})
        m = task["methods"].setdefault(r["method"], {
            "seeds": [], "success": [], "return": [], "steps_to_80": [], "wall_seconds": [],
            "trained_steps": [], "episode_success": [], "validation_success": [],
            "learner": r.get("learner"), "skills": [], "budget_steps": r["budget_steps"],
            "pretrain_steps": r["pretrain_steps"], "curve": {"steps": [], "success": []}})
        at_budget = next(p for p in r["curve"] if p["steps"] == r["budget_steps"])
        m["seeds"].append(r["seed"])
        m["success"].append(at_budget["success"])
        m["return"].append(at_budget["return"])
        untrained = 0 if at_budget["success"] >= SUCCESS_BAR else None  # a baseline trains nothing
        m["steps_to_80"].append(_steps_to(r["curve"], SUCCESS_BAR) if r["trained_steps"]
                                else untrained)
        m["wall_seconds"].append(r["wall_seconds"])
        m["trained_steps"].append(r["trained_steps"])
        m["skills"].append(r["skills"])
        m["episode_success"].append(at_budget.get("episode_success"))
        m["validation_success"].append((r.get("validation") or {}).get("success"))
        steps = [p["steps"] for p in r["curve"]]
        if not m["curve"]["steps"]:
            m["curve"]["steps"] = steps
            m["curve"]["success"] = [[] for _ in steps]
        for row, point in zip(m["curve"]["success"], r["curve"]):
            row.append(point["success"])
        past_points = [p for p in r["curve"] if p["steps"] > r["budget_steps"]]
        if past_points:  # SAC trained on past the budget: its episodes, to compare at a cost
            on = m.setdefault("episode_success_past_budget", {
                "steps": [p["steps"] for p in past_points],
                "success": [[] for _ in past_points]})
            for row, point in zip(on["success"], past_points):
                row.append(point.get("episode_success"))
    for r in sorted(past, key=lambda r: (r["task"], r["method"], r["seed"])):
        m = tasks.get(r["task"], {}).get("methods", {}).get(r["method"])
        if m is None:  # a run past the budget without its budget's run: nothing to stand beside
            continue
        on = m.setdefault("past_budget", {"steps": [point["steps"] for point in r["curve"]],
                                          "seeds": [], "success": [[] for _ in r["curve"]],
                                          "trained_steps": [], "wall_seconds": []})
        on["seeds"].append(r["seed"])
        on["trained_steps"].append(r["trained_steps"])
        on["wall_seconds"].append(r["wall_seconds"])
        for row, point in zip(on["success"], r["curve"]):
            row.append(point["success"])
    for task_id, task in tasks.items():
        for m in task["methods"].values():
            m["success_mean"] = float(np.mean(m["success"]))
            if "past_budget" in m:
                m["past_budget"]["success_mean"] = [float(np.mean(row))
                                                    for row in m["past_budget"]["success"]]
        task.update(analyse(task["methods"]))
        used = {ref for m in task["methods"].values() for ref in m["skills"] if ref}
        family = success_twin(task_id)  # a built-in sparse task: its dense twin's rules
        held = {c["skills"]: {k: v for k, v in c.items() if k not in ("task", "skills")}
                for c in coverage or () if c["task"] == family and c["skills"] in used}
        if held:
            task["coverage"] = dict(sorted(held.items()))
        found = [c for c in shortcuts or () if c["task"] == family]
        if found:
            task["shortcuts"] = {"bar": found[0]["bar"], "success": found[0]["success"]}
    return {**meta, "tasks": tasks}


def covered(entry: dict) -> list[str]:
    """The targets some primitive of a library performs alone (best share ≥ ``COVERED``)."""
    return [label for label, best in zip(entry["labels"], entry["best"])
            if best is not None and best >= COVERED]


def _best(task: dict, library: str) -> tuple[str | None, dict | None]:
    """The best master of family ``library`` on a task: the one chosen on validation
    episodes; in a report without validation figures (the first edition's), the highest
    held-out mean."""
    from evaluation.downstream_stats import MODES, split_method

    methods = task["methods"]
    name = task.get("best", {}).get(library)
    if name is None and not task.get("best"):
        named = [k for k in methods if split_method(k) in {(library, m) for m in MODES}]
        name = max(named, key=lambda k: methods[k]["success_mean"], default=None)
    return name, methods.get(name)


def _median_steps(m: dict) -> float:
    steps = [s if s is not None else math.inf for s in m["steps_to_80"]]
    return float(np.median(steps))


#: the targets of the second edition (issue 43): a library's best master within ORACLE_GAP of
#: its scripted oracle; on HalfCheetah's sparse task the best LTS master at HC_TARGET and SAC +
#: HC_MARGIN
ORACLE_GAP, HC_TARGET, HC_MARGIN = 0.05, 0.8, 0.3


def expectations(report: dict) -> list[str]:
    """The benchmark's questions answered from its numbers: a claim only where the 95 %
    intervals separate, a tie printed as a tie, a target's miss stated as a miss."""
    lines = []
    for task_id, task in report["tasks"].items():
        methods = task["methods"]
        head = f"- `{task_id}`:"
        for c in task.get("comparisons", ()):
            a, b = c["methods"]
            lines.append(f"{head} {c['a']} (`{a}`) {c['a_mean']:.2f} vs {c['b']} (`{b}`) "
                         f"{c['b_mean']:.2f}: P({c['a']} > {c['b']}) = {c['p_improvement']:.2f} "
                         f"[{c['ci'][0]:.2f}, {c['ci'][1]:.2f}]; {_claim(c)}")
        lts_name, lts = _best(task, "lts")
        sac = methods.get("sac")
        from evaluation.downstream_stats import split_method

        families = dict.fromkeys(f for f, _ in map(split_method, methods) if f is not None)
        for library in families:
            name, best = _best(task, library)
            oracle = methods.get(f"{library}-oracle")
            if best is not None and oracle is not None:
                ok = best["success_mean"] >= oracle["success_mean"] - ORACLE_GAP
                trivial = (" — the oracle itself is at the trivial level: the library holds "
                           "nothing to select for this task" if oracle["success_mean"]
                           <= ORACLE_GAP else "")
                lines.append(f"{head} target best {library.upper()} master ≥ its oracle − "
                             f"{ORACLE_GAP}: `{name}` {best['success_mean']:.2f} against "
                             f"{oracle['success_mean']:.2f} ({'met' if ok else 'missed'}"
                             f"{trivial})")
                lines += _reward_not_success(head, name, best, f"{library}-oracle", oracle)
        if lts is not None and sac is not None and \
                task_id.startswith("skilllib/HalfCheetahVelocityScheduleSparse-"):
            ok = lts["success_mean"] >= max(HC_TARGET, sac["success_mean"] + HC_MARGIN)
            lines.append(f"{head} target best LTS master ≥ {HC_TARGET} and ≥ SAC + {HC_MARGIN}: "
                         f"{lts['success_mean']:.2f} against SAC's {sac['success_mean']:.2f} "
                         f"({'met' if ok else 'missed'})")
        if lts is not None and sac is not None:
            a, b = _median_steps(lts), _median_steps(sac)
            if not (math.isinf(a) and math.isinf(b)):
                lines.append(f"{head} steps to {SUCCESS_BAR:.0%} success (median over seeds): "
                             f"best LTS master `{lts_name}` {_fmt_steps(a)}, SAC from scratch "
                             f"{_fmt_steps(b)}")
        lines += _cost_counted_whole(head, task)
        last = sac_past_budget(task)
        if last and lts is not None:
            final = float(np.mean(sac["curve"]["success"][sac["curve"]["steps"].index(last)]))
            caught = final >= lts["success_mean"]
            lines.append(f"{head} SAC from scratch at {last / task['budget_steps']:g}× the "
                         f"budget ({_fmt_steps(last)}): {final:.2f} against the best LTS "
                         f"master's {lts['success_mean']:.2f} at 1× "
                         f"({'caught up' if caught else 'not caught up'})")
        lines += _past_budget_lines(head, task)
        for library in families:  # lts, diayn and any variant family (lts-spread)
            held = {ref: c for ref, c in task.get("coverage", {}).items()
                    if ref.split("@")[0].split("/")[-1] == library}
            if held:
                n = len(next(iter(held.values()))["labels"])
                counts = ", ".join(f"{len(covered(c))}" for c in held.values())
                lines.append(f"{head} targets a {library.upper()} primitive performs alone "
                             f"(≥ {COVERED:.0%} of its segments), of {n}: {counts} (per "
                             f"library: {', '.join(held)})")
        passed = {k: v for k, v in task.get("shortcuts", {}).get("success", {}).items()
                  if v > task["shortcuts"]["bar"]}
        if passed:
            lines.append(f"{head} shortcuts above the bar {task['shortcuts']['bar']}: "
                         + ", ".join(f"{k} {v:.2f}" for k, v in passed.items()))
    return lines


def _reward_not_success(head: str, name: str, master: dict, oracle_name: str,
                        oracle: dict) -> list[str]:
    """Where a master earns more of the task's reward than its library's oracle yet meets
    fewer segments (by more than ``ORACLE_GAP``), the learner did its job on a reward that does
    not lead to the success rule: a dense shaping that pays nearness to a target, not its
    window. Said so, since it is the task's reward, not the learner, to mend."""
    if not (master.get("return") and oracle.get("return")):
        return []
    ours, theirs = float(np.mean(master["return"])), float(np.mean(oracle["return"]))
    if ours <= theirs or master["success_mean"] >= oracle["success_mean"] - ORACLE_GAP:
        return []
    return [f"{head} `{name}` earns more reward than `{oracle_name}` (return {ours:.1f} against "
            f"{theirs:.1f}) yet meets fewer segments ({master['success_mean']:.2f} against "
            f"{oracle['success_mean']:.2f}): it learned its reward, and on this task the reward "
            f"and the success rule disagree"]


def _past_budget_lines(head: str, task: dict) -> list[str]:
    """The masters still rising at the budget, trained on past it: where they end, beside SAC
    from scratch at the same steps where it trained that far."""
    lines = []
    sac = task["methods"].get("sac")
    sac_at = dict(zip(sac["curve"]["steps"], sac["curve"]["success"])) if sac else {}
    for name, m in task["methods"].items():
        p = m.get("past_budget")
        if not p:
            continue
        last, final = p["steps"][-1], p["success_mean"][-1]
        versus = (f"; SAC from scratch there {float(np.mean(sac_at[last])):.2f}"
                  if last in sac_at else "")
        lines.append(f"{head} `{name}`, still rising at the budget, trained on to "
                     f"{last / task['budget_steps']:g}× it ({_fmt_steps(last)}): "
                     f"{final:.2f} (at the budget {m['success_mean']:.2f}; "
                     f"{len(p['seeds'])} seeds){versus}")
    return lines


def _cost_counted_whole(head: str, task: dict) -> list[str]:
    """Where a family's best master beats SAC from scratch at the budget (the intervals
    separate), the cost counted whole: its library's pretraining plus the budget, against SAC
    trained to that total (the whole-cost comparison; a claim only where the intervals
    separate), or the note that SAC was not trained as far."""
    from evaluation.downstream_stats import at_whole_cost

    lines = []
    sac = task["methods"].get("sac")
    comparisons = task.get("comparisons", ())
    for c in comparisons:
        name = c["methods"][0]
        if c["b"] != "sac" or not c["verdict"].startswith(f"{name} > "):
            continue
        m = task["methods"][name]
        total = (m.get("pretrain_steps") or 0) + task["budget_steps"]
        whole = at_whole_cost(comparisons, c["a"])
        reached = [(s, row) for s, row in zip(sac["curve"]["steps"], sac["curve"]["success"])
                   if s >= total]
        if whole is not None:
            low, high = whole["b_interval95"]
            lines.append(f"{head} cost counted whole: `{name}` used {_fmt_steps(total)} steps "
                         f"(pretraining + budget), {m['success_mean']:.2f}; SAC from scratch at "
                         f"{_fmt_steps(whole['b_steps'])}: {whole['b_mean']:.2f} [{low:.2f}, "
                         f"{high:.2f}]; P({name} > SAC) = {whole['p_improvement']:.2f}: "
                         + ("the library still wins (the 95 % intervals separate)"
                            if whole["verdict"].startswith(f"{name} > ") else
                            "SAC wins at the same cost (the 95 % intervals separate)"
                            if whole["verdict"].startswith("sac > ") else
                            "a tie at the same cost (the 95 % intervals overlap)"))
        elif reached:  # an older report: SAC's per-seed means there, no episodes to compare
            steps, row = reached[0]
            won = m["success_mean"] > max(row) if row else False
            lines.append(f"{head} cost counted whole: `{name}` used {_fmt_steps(total)} steps "
                         f"(pretraining + budget), {m['success_mean']:.2f}; SAC from scratch at "
                         f"{_fmt_steps(steps)}: {float(np.mean(row)):.2f} "
                         f"({'the library still wins' if won else 'SAC catches up'}; "
                         f"per-seed SAC best {max(row):.2f}; no episodes to compare)")
        else:
            lines.append(f"{head} cost counted whole: `{name}` used {_fmt_steps(total)} steps "
                         f"(pretraining + budget); SAC from scratch was trained to "
                         f"{_fmt_steps(max(sac['curve']['steps']))} only — the win holds per "
                         f"budget, not per total cost, until SAC runs to {_fmt_steps(total)} "
                         f"(`skilllib downstream --extend TASK`)")
    return lines


def _claim(c: dict) -> str:
    """A comparison's words: a claim where the intervals separate, else a tie."""
    a, b = c["methods"]
    if c["verdict"].startswith(f"{a} > "):
        return f"**{c['a']} better** (the 95 % intervals separate)"
    if c["verdict"].startswith(f"{b} > "):
        return f"**{c['b']} better** (the 95 % intervals separate)"
    return "a tie (the 95 % intervals overlap)"


def _fmt_steps(steps: float | None) -> str:
    if steps is None or math.isinf(steps):
        return "never"
    return f"{steps / 1000:g}k" if steps else "0"


def markdown(report: dict) -> str:
    lines = ["# Downstream tasks: a skill library against learning from scratch", "",
             f"- created: {report.get('created', '?')}; this run's time "
             f"{report.get('wall_seconds', 0):.0f} s (jobs reused or joined from earlier runs "
             f"cost it nothing), every job's own wall time summed {jobs_seconds(report):.0f} s;"
             f" seeds {report.get('seeds')}; {report.get('eval_episodes')} held-out episodes "
             f"per checkpoint (seeds disjoint from training); masters decide every "
             f"{report.get('hold')} base steps" + _extended(report) + (
                 "; --quick (a smoke run: one seed, a sixteenth of the budgets)"
                 if report.get("quick") else ""),
             ""]
    for task_id, task in report["tasks"].items():
        steps_cols = _all_steps(task)
        lines += [f"## {task_id}", "", f"Budget: {task['budget_steps']} base env steps per "
                  f"method. Success at the budget: the mean and the interquartile mean over "
                  f"seeds × held-out episodes, each with its 95 % stratified bootstrap interval "
                  f"(rliable); validation: the mean over the seeds' own validation episodes "
                  f"(what `best` chooses on).", "",
                  "| method | learner | library pretraining steps | trained steps | success at "
                  "budget [95% CI] | IQM [95% CI] | per seed | validation | return | steps to "
                  "80% (per seed) | wall s a seed | "
                  + " | ".join(f"@{s / 1000:g}k" for s in steps_cols) + " |",
                  "|---|---|---|---|---|---|---|---|---|---|---|" + "---|" * len(steps_cols)]
        for name, m in task["methods"].items():
            low, high = m["success_interval95"]
            iqm = (f"{m['iqm']:.2f} [{m['iqm_interval95'][0]:.2f}, "
                   f"{m['iqm_interval95'][1]:.2f}]" if "iqm" in m else "—")
            validation = [v for v in m.get("validation_success", ()) if v is not None]
            curve = dict(zip(m["curve"]["steps"], m["curve"]["success"]))
            cells = [f"{np.mean(curve[s]):.2f}" if s in curve else "" for s in steps_cols]
            checked = f"{np.mean(validation):.2f}" if validation else "—"
            lines.append(
                f"| {name} | {m.get('learner') or '—'} | {m['pretrain_steps'] or '—'} | "
                f"{max(m['trained_steps'])} | {m['success_mean']:.2f} [{low:.2f}, {high:.2f}] | "
                f"{iqm} | {', '.join(f'{v:.2f}' for v in m['success'])} | {checked} | "
                f"{np.mean(m['return']):.1f} | "
                f"{', '.join(_fmt_steps(s) for s in m['steps_to_80'])} | "
                f"{np.mean(m['wall_seconds']):.0f} | " + " | ".join(cells) + " |")
        if task.get("best"):
            lines += ["", "Best master of each library, chosen on validation episodes: "
                      + ", ".join(f"{lib.upper()} `{name}`" for lib, name in task["best"].items())
                      + "."]
        lines += _past_budget_table(task)
        if task.get("comparisons"):
            lines += ["", "| comparison | means | P(a > b) [95% CI] | verdict |",
                      "|---|---|---|---|"]
            for c in task["comparisons"]:
                a, b = c["methods"]
                lines.append(f"| {c['a']} (`{a}`) vs {c['b']} (`{b}`) | {c['a_mean']:.2f} vs "
                             f"{c['b_mean']:.2f} | {c['p_improvement']:.2f} [{c['ci'][0]:.2f}, "
                             f"{c['ci'][1]:.2f}] | {_claim(c)} |")
        if task.get("shortcuts"):
            bar = task["shortcuts"]["bar"]
            lines += ["", f"Scripted shortcuts (no library, never reading the schedule) on the "
                      f"held-out episodes; fair rules hold each at or below {bar}:", "",
                      "| shortcut | success |", "|---|---|"]
            lines += [f"| {k} | {v:.2f}{' (above the bar)' if v > bar else ''} |"
                      for k, v in task["shortcuts"]["success"].items()]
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
        lines += ["", f"![learning curves]({curve_file(task_id)})", ""]
    lines += ["## What the numbers say", "", *expectations(report), "",
              "![final success](final_success.png)", ""]
    return "\n".join(lines)


def _past_budget_table(task: dict) -> list[str]:
    """The masters trained on past the budget (still rising at it): their mean success at
    every whole budget of that run, SAC's beside where it trained as far."""
    past = {name: m["past_budget"] for name, m in task["methods"].items() if "past_budget" in m}
    if not past:
        return []
    steps = sorted({s for p in past.values() for s in p["steps"]})
    rows = {**past}
    sac = task["methods"].get("sac")
    if sac is not None:
        rows["sac"] = {"steps": sac["curve"]["steps"],
                       "success_mean": [float(np.mean(r)) for r in sac["curve"]["success"]]}
    lines = ["", "Masters still rising at the budget (their mean success rose by "
             f"{STILL_RISING:g} or more over its second half), trained again: the budget's run, "
             "then on past it (mean success over the seeds; at the budget this run's own "
             "measure, through torch, where the table above has the exported policy's):", "",
             "| method | " + " | ".join(f"@{s / 1000:g}k" for s in steps) + " |",
             "|---|" + "---|" * len(steps)]
    for name, p in rows.items():
        at = dict(zip(p["steps"], p["success_mean"]))
        lines.append(f"| {name} | " + " | ".join(f"{at[s]:.2f}" if s in at else ""
                                                 for s in steps) + " |")
    return lines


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


def jobs_seconds(report: dict) -> float:
    """Every job's own wall time, summed (a job reused or joined counts what it cost then)."""
    return float(sum(sum(m["wall_seconds"]) + sum(m.get("past_budget", {}).get(
        "wall_seconds", ())) for task in report["tasks"].values()
        for m in task["methods"].values()))


def _all_steps(task: dict) -> list[int]:
    return sorted({s for m in task["methods"].values() for s in m["curve"]["steps"]})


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
    pairs ``wanted(task, method)`` accepts (the report keeps the return and each episode's
    success at the budget only)."""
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
                episodes = (m.get("episode_success") or [None] * len(m["seeds"]))[s]
                checked = (m.get("validation_success") or [None] * len(m["seeds"]))[s]
                curve = [{"steps": st, "success": row[s],
                          "return": m["return"][s] if st == m["budget_steps"] else None}
                         for st, row in zip(m["curve"]["steps"], m["curve"]["success"])]
                for point in curve:
                    if point["steps"] == m["budget_steps"] and episodes is not None:
                        point["episode_success"] = episodes
                rows.append({
                    "task": task_id, "method": method, "seed": seed,
                    "budget_steps": m["budget_steps"], "pretrain_steps": m["pretrain_steps"],
                    "skills": m["skills"][s], "trained_steps": m["trained_steps"][s],
                    "wall_seconds": m["wall_seconds"][s], "learner": m.get("learner"),
                    "validation": None if checked is None else {"success": checked},
                    "curve": curve})
    return rows
