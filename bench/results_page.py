"""Write docs/results.md (the current figures) and README.md's Table 1 block from their
sources, so that they cannot drift.

    python bench/results_page.py            # writes docs/results.md and README's block
    python bench/results_page.py --check    # exit 1 when either is not what it writes

Sources: the shipped manifests (``skilllib/pretrained/``: every library version's figures and
every master's held-out evaluation) and the latest benchmark outputs kept in
``bench/results/NAME.json`` by ``python bench/record.py NAME -- COMMAND``. The history of
experiments is in docs/history/.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from evaluation.downstream_report import jobs_seconds, sac_past_budget, short_name
from evaluation.judge import JUDGE_PROTOCOL
from evaluation.report import table1_lines
from evaluation.shipping_bar import CALIBRATION_BAR, JUMP_BAR, skill_misses
from skilllib import SkillLibrary, pretrained
from skilllib.cli.usage import report_errors
from skilllib.quality import non_crossing

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
PAGE = ROOT / "docs" / "results.md"
README = ROOT / "README.md"
BLOCKS = {"table1": ("<!-- table1:begin (bench/results_page.py writes this block) -->",
                     "<!-- table1:end -->"),
          "downstream": ("<!-- downstream:begin (bench/results_page.py writes this block) -->",
                         "<!-- downstream:end -->")}


def _record(name: str) -> dict | None:
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _provenance(record: dict) -> str:
    note = f"; {record['note']}" if record.get("note") else ""
    return (f"`{record['command']}` on {record['machine']}, {record['date'][:10]} "
            f"({record['wall_seconds']:.0f} s{note})")


def _f(value, digits: int = 3) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def table1_section() -> list[str]:
    record = _record("table1")
    lines = ["## Table 1", ""]
    if record is None:
        return [*lines, "Not measured yet: `python bench/record.py table1 -- python "
                        "bench/table1_record.py`.", ""]
    result = record["result"]
    lines += [f"Transition success %, pooled over the shipped seeds of each library (every "
              f"version, `--versions all`), {result['trials']} trials per ordered pair and "
              f"seed, with Wilson 95% intervals and the per-seed range; the paper's value in "
              f"brackets. {_provenance(record)}.", ""]
    lines += table1_lines(result["document"])
    return lines


def _purity(metrics: dict) -> str:
    """The judge purity, with the judge protocol it was measured under when that is older than
    today's (those versions' purity is due to be measured again)."""
    protocol = metrics.get("judge_protocol", 1)
    old = f" (protocol {protocol})" if protocol < JUDGE_PROTOCOL else ""
    return f"{metrics['judge_purity']:.3f}{old}"


def skills_section(lib: SkillLibrary) -> list[str]:
    lines = ["## Shipped skill libraries", "",
             "Every version's figures as its manifest records them (`skilllib library show "
             "NAME@VERSION`); the shipping bar is defined in `evaluation/shipping_bar.py` "
             f"(LTS smoothness: calibration <= {CALIBRATION_BAR}, largest jump <= {JUMP_BAR}). "
             "\"Non-crossing\" is the same two figures over the pairs whose largest jump crosses "
             "no third primitive's states (`skilllib.quality.non_crossing`).", "",
             "| library | seed | env steps | train s | held-out accuracy | judge purity | "
             "calibration | largest jump | non-crossing pairs: calibration / jump | misses |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    meeting = total = 0
    for name in lib.names():
        if name.endswith("-master"):
            continue
        env, algorithm = name.split("/")
        for version in lib.versions(name):
            manifest = lib.manifest(name, version)
            m = manifest["metrics"]
            misses = skill_misses(env, algorithm, m)
            meeting += not misses
            total += 1
            pairs = m.get("transition_pairs")
            nc = non_crossing(pairs) if pairs else None
            nc_text = "—" if nc is None else (
                f"{nc['pairs']}: {_f(nc['calibration_error'])} / {_f(nc['largest_jump'])}")
            lines.append(
                f"| {name}@{version} | {manifest['training']['seed']} | {m['env_steps']} | "
                f"{m['wall_seconds']:.0f} | {m['heldout_primitive_accuracy']:.3f} | "
                f"{_purity(m)} | {m['transition_calibration_error']:.3f} | "
                f"{m['transition_largest_jump']:.3f} | {nc_text} | "
                f"{', '.join(misses) or '—'} |")
    lines += ["", f"{meeting} of {total} shipped skill versions meet the whole shipping bar.", ""]
    return lines


def primitives_section(lib: SkillLibrary) -> list[str]:
    """What each shipped primitive does: its judge features' means over Table 1's reference
    episodes (steps 200-700 of each) and the steps it stays alive of 700, from the manifests."""
    lines = ["## What the primitives do", "",
             "Each primitive run alone with its deterministic action from 20 held-out seeds for "
             "700 steps: the mean of each judge feature over steps 200–700 (the whole episode "
             "where it ended sooner; the env spec names the dims) and, in brackets, the mean "
             "steps alive of 700 (an env that ends an episode on a fall), as each manifest "
             "records them.", ""]
    rows, width = [], 0
    for name in lib.names():
        if name.endswith("-master"):
            continue
        for version in lib.versions(name):
            manifest = lib.manifest(name, version)
            names = manifest["env"]["spec"]["feature_names"]
            cells = [", ".join(f"{v:+.2f}" for v in p["mean"])
                     + f" ({p['mean_live_steps']:.0f})"
                     for p in manifest["metrics"]["primitive_features"]]
            width = max(width, len(cells))
            rows.append((f"{name}@{version}", ", ".join(names), cells))
    lines += ["| library | features | " + " | ".join(f"primitive {i}" for i in range(width))
              + " |", "|---|---|" + "---|" * width]
    lines += [f"| {label} | {names} | " + " | ".join(cells + ["—"] * (width - len(cells)))
              + " |" for label, names, cells in rows]
    return [*lines, ""]


def masters_section(lib: SkillLibrary) -> list[str]:
    lines = ["## Shipped masters", "",
             "Each master's held-out Table 1 success (its own trials, judged as Table 1 judges) "
             "beside the scripted smooth controller on the same trials, pooled over the seeds: "
             "for each skill version its latest master (the one Table 1 runs). Recipe: plain "
             "(PPO from scratch, the last policy) or residual (a correction to the smooth "
             "controller's choice, the best evaluation kept; docs/design.md).",
             "", "| master | seeds | recipe | trials | master % | smooth % | master − smooth |",
             "|---|---|---|---|---|---|---|"]
    for name in lib.names():
        if not name.endswith("-master"):
            continue
        latest: dict[int, dict] = {}  # skills version -> its latest master's manifest
        for v in lib.versions(name):
            m = lib.manifest(name, v)
            if "success_pct" in m["metrics"]:
                latest[m["skills"]["version"]] = m
        if not latest:
            continue
        rows = [m["metrics"] for m in latest.values()]
        recipes = sorted({"residual" if m["training"]["config"].get("residual") else "plain"
                          for m in latest.values()})
        trials = sum(m["trials"] for m in rows)
        master = sum(m["success_pct"] * m["trials"] for m in rows) / trials
        smooth = sum(m["smooth_success_pct"] * m["trials"] for m in rows) / trials
        lines.append(f"| {name} | {len(rows)} | {', '.join(recipes)} | {trials} | "
                     f"{master:.1f} | {smooth:.1f} | {master - smooth:+.1f} |")
    return [*lines, ""]


DOWNSTREAM = ROOT / "docs" / "downstream" / "report.json"


def downstream_lines(path: Path = DOWNSTREAM) -> list[str]:
    """The downstream benchmark's table from its report.json (:func:`second_edition_lines`)."""
    if not path.is_file():
        return ["The downstream benchmark has not been run into docs/downstream/ yet."]
    return second_edition_lines(json.loads(path.read_text()))


def _interval(m: dict | None) -> str:
    if m is None:
        return "—"
    low, high = m["success_interval95"]
    return f"{m['success_mean']:.2f} [{low:.2f}, {high:.2f}]"


def second_edition_lines(report: dict) -> list[str]:
    """Per task: SAC from scratch, and for each library family its master chosen on
    validation episodes and its scripted oracle, each at the budget with its 95 % interval;
    then, per task, the best masters against SAC in words (a claim only where the intervals
    separate), SAC past the budget where it trained on, and a chosen master past the budget
    where it was still rising there."""
    from evaluation.downstream_stats import at_whole_cost, ordered_families, split_method

    tasks = report["tasks"]
    families = ordered_families(m for task in tasks.values() for m in task["methods"])
    seeds = report["seeds"]
    lines = [f"Held-out success at the budget: the mean over {len(seeds)} seeds × "
             f"{report['eval_episodes']} held-out episodes with its 95 % stratified-bootstrap "
             f"interval (rliable), from `docs/downstream/report.json` ({report['created'][:10]}; "
             f"every job's wall time summed {jobs_seconds(report) / 3600:.1f} h). For each "
             "library: its master chosen on validation episodes (the mode in brackets) and its "
             "scripted oracle (for each target, the primitive that meets it most often):", "",
             "| task | budget | SAC from scratch | " + " | ".join(
                 f"{f}: best master | {f} oracle" for f in families) + " |",
             "|---|---|---|" + "---|---|" * len(families)]
    for task_id, task in tasks.items():
        methods = task["methods"]
        cells = [_interval(methods.get("sac"))]
        for f in families:
            best = task["best"].get(f)
            cells.append("—" if best is None else
                         f"{_interval(methods[best])} ({split_method(best)[1]})")
            cells.append(_interval(methods.get(f"{f}-oracle")))
        lines.append(f"| {short_name(task_id)} | {task['budget_steps'] // 1000}k | "
                     + " | ".join(cells) + " |")
    lines.append("")
    for task_id, task in tasks.items():
        words = []

        def word(c: dict) -> str:
            name, other = c["methods"]
            return ("above" if c["verdict"].startswith(f"{name} > ") else
                    "below" if c["verdict"].startswith(f"{other} > ") else "ties")

        comparisons = task.get("comparisons", ())
        for c in comparisons:
            if c["b"] != "sac" or not c["a"].startswith("best-"):
                continue
            family = c["a"][5:]
            said = f"{family} {word(c)} SAC"
            whole = at_whole_cost(comparisons, c["a"])
            if whole is not None:  # SAC trained to the library's whole cost
                said += (f" (at the library's whole cost, SAC at {whole['b_steps'] // 1000}k: "
                         f"{word(whole)})")
            words.append(said)
        past = sac_past_budget(task)
        extended = ""
        if past:
            curve = task["methods"]["sac"]["curve"]
            extended = "; SAC trained on past the budget: " + ", ".join(
                f"{sum(row) / len(row):.2f} at {steps // 1000}k"
                for steps, row in zip(curve["steps"], curve["success"])
                if steps > task["budget_steps"])
        for name in task["best"].values():  # a chosen master still rising, trained on
            past = task["methods"][name].get("past_budget")
            if past:
                extended += f"; `{name}` trained on past the budget: " + ", ".join(
                    f"{mean:.2f} at {steps // 1000}k" for steps, mean in
                    zip(past["steps"], past["success_mean"]) if steps > task["budget_steps"])
        if words:
            lines.append(f"- {short_name(task_id)}, each library's best master at the budget "
                         f"(the intervals apart or a tie): {', '.join(words)}{extended}.")
    return lines


def downstream_section() -> list[str]:
    return ["## Downstream tasks", "", *downstream_lines(), "",
            "Each master's library pretraining steps, the per-seed figures, the learning curves "
            "and the benchmark's questions answered are in "
            "[downstream/report.md](downstream/report.md).", ""]


def speed_section() -> list[str]:
    lines = ["## Speed", ""]
    train = _record("train_throughput")
    if train is not None:
        lines += [f"Skill trainer against plain SB3 SAC (same networks, env and settings; "
                  f"{_provenance(train)}):", "",
                  "| env | LTS trainer (fast) env-steps/s | reference trainer | plain SB3 SAC "
                  "(no skill objective) | fast / reference | fast / plain SB3 |",
                  "|---|---|---|---|---|---|"]
        for env, row in train["result"]["results"].items():
            plain = row.get("sb3_sac_steps_per_s")
            cells = [env, f"{row['lts_steps_per_s']:.0f}",
                     f"{row['reference_lts_steps_per_s']:.0f}",
                     "—" if plain is None else f"{plain:.0f}",
                     f"{row['lts_ratio_vs_reference']:.2f}",
                     "—" if plain is None else f"{row['lts_ratio']:.2f}"]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    runtime = _record("runtime_overhead")
    if runtime is not None:
        lines += [f"`SkillSet.act` and `discriminate` with every input check, against the bare "
                  f"onnxruntime call on the same feed (median call; {_provenance(runtime)}). "
                  f"The latent: made by `SkillSet.latent` (made), the caller's own float32 "
                  f"(B, N), (N,) and float64 arrays of the same values each call (own, 1-D, "
                  f"f64: a small latent whose bytes passed is not checked again), and new "
                  f"values every call (new: checked every call). Ratios to the bare call:",
                  "", "| skills | batch | bare act µs | made | own | 1-D | f64 | new | "
                  "discriminate |", "|---|---|---|---|---|---|---|---|---|"]
        for row in runtime["result"]["rows"]:
            cells = [row["act_ratio"], row.get("act_own_z_ratio"),
                     row.get("act_own_1d_z_ratio"), row.get("act_own_f64_z_ratio"),
                     row.get("act_new_z_ratio"), row["discriminate_ratio"]]
            lines.append(f"| {row['skills']} | {row['batch']} | {row['bare_act_us']:.1f} | "
                         + " | ".join("—" if c is None else f"{c:.2f}" for c in cells) + " |")
        lines.append("")
    return lines


def page() -> str:
    lib = pretrained()
    lines = ["# Current results", "",
             "Generated by `python bench/results_page.py` from the shipped manifests and the "
             "latest benchmark outputs (`bench/results/`); do not edit it by hand. Every figure "
             "names the command that produced it. The experiments that led here, round by "
             "round, are in [history/](history/README.md).", ""]
    lines += table1_section()
    lines += skills_section(lib)
    lines += primitives_section(lib)
    lines += masters_section(lib)
    lines += downstream_section()
    lines += speed_section()
    return "\n".join(lines).rstrip() + "\n"


def readme_block() -> str:
    """README's Table 1: the pooled cells beside the paper's, from the same record."""
    record = _record("table1")
    if record is None:
        return "Table 1 has not been measured yet (docs/results.md says how)."
    result = record["result"]
    rows = [line for line in table1_lines(result["document"]) if line.startswith("|")]
    return "\n".join([
        f"Transition success % from the shipped libraries, every seed pooled ({result['trials']} "
        f"trials per ordered pair and seed), Wilson 95% interval and per-seed range, the "
        f"paper's value in brackets; ⚠ marks a library whose judge purity is below 0.9 "
        f"(`python bench/table1_pooled.py`, {record['date'][:10]}):", "", *rows])


def readme_text() -> str:
    """README.md with its generated blocks (Table 1, downstream) as this script writes them."""
    text = README.read_text()
    for key, body in (("table1", readme_block()), ("downstream", "\n".join(downstream_lines()))):
        begin, end = BLOCKS[key]
        if begin not in text or end not in text:
            raise ValueError(f"{README} lacks the markers {begin} ... {end}")
        head, rest = text.split(begin, 1)
        _, tail = rest.split(end, 1)
        text = f"{head}{begin}\n{body}\n{end}{tail}"
    return text


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="exit 1 when docs/results.md differs from what this writes")
    args = parser.parse_args()
    pages = {PAGE: page(), README: readme_text()}
    if args.check:
        stale = [str(p) for p, text in pages.items() if not p.is_file() or p.read_text() != text]
        if stale:
            print(f"skilllib: error: {', '.join(stale)} stale: run python bench/results_page.py",
                  file=sys.stderr)
            return 1
        return 0
    for path, text in pages.items():
        path.write_text(text)
    print(json.dumps({"written": [str(p) for p in pages]}))
    return 0


if __name__ == "__main__":
    sys.exit(report_errors(main))
