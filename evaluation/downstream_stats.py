"""The downstream benchmark's statistics, as RL papers now report them (rliable; Agarwal et al.
2021, "Deep RL at the edge of the statistical precipice").

A method's scores on a task are a (seeds, episodes) matrix of held-out episode successes at the
budget (every method meets the same held-out episodes). Its point estimates are the mean and
the interquartile mean (IQM) of all of them; its 95 % intervals are rliable's stratified
bootstrap intervals with ``task_bootstrap``: the episodes (columns) resampled with replacement,
then the seeds (rows) within each, so that both the seeds' and the episodes' noise widen them. A
comparison of two methods is the probability of improvement P(X > Y) with its interval
(rliable's independent stratified bootstrap of each method's seeds per episode); a
claim ("A beats B") stands only where the two methods' intervals do not overlap, and anything
else is printed as a tie.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from skilllib.errors import MissingDependencyError

__all__ = ["BOOTSTRAP_REPS", "analyse", "compare", "estimates", "iqm", "ordered_families", "pairs_for",
           "probability_of_improvement", "split_method", "verdict"]

BOOTSTRAP_REPS = 2000
CONFIDENCE = 0.95


def _rliable():
    try:
        from rliable import library, metrics
    except ImportError as err:
        raise MissingDependencyError(
            f"the downstream report's statistics need rliable ({err}): "
            f"pip install 'skilllib[stats]'") from None
    return library, metrics


def _bootstrap(library, data, func, seed: int):
    """rliable's stratified bootstrap, reproducible from ``seed``: its resampling draws from
    numpy's global generator (its ``random_state`` argument is passed to arch and unused), so
    that generator is seeded for the call and given back as it was."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        return library.get_interval_estimates(data, func, task_bootstrap=True,
                                              reps=BOOTSTRAP_REPS,
                                              confidence_interval_size=CONFIDENCE)
    finally:
        np.random.set_state(state)


def _matrix(scores) -> np.ndarray:
    matrix = np.asarray(scores, dtype=np.float64)
    if matrix.ndim != 2 or not matrix.size:
        raise ValueError(f"scores must be a non-empty (seeds, episodes) matrix, got shape "
                         f"{matrix.shape}")
    return matrix


def estimates(scores: dict[str, Any], seed: int = 0) -> dict[str, dict[str, Any]]:
    """Per method: ``mean`` and ``iqm`` with their 95 % stratified bootstrap intervals
    (``mean_ci``, ``iqm_ci``), and ``n`` (seeds, episodes)."""
    library, _ = _rliable()
    matrices = {name: _matrix(s) for name, s in scores.items()}

    def both(x: np.ndarray) -> np.ndarray:
        return np.array([np.mean(x), iqm(x)])

    points, intervals = _bootstrap(library, matrices, both, seed)
    return {name: {"mean": float(points[name][0]), "iqm": float(points[name][1]),
                   "mean_ci": [float(intervals[name][0][0]), float(intervals[name][1][0])],
                   "iqm_ci": [float(intervals[name][0][1]), float(intervals[name][1][1])],
                   "n": list(matrices[name].shape)}
            for name in matrices}


def iqm(x: np.ndarray) -> float:
    """The interquartile mean of every score: rliable's ``metrics.aggregate_iqm`` (scipy's
    ``trim_mean(x.ravel(), 0.25)``) without scipy's per-call overhead (~2 ms, 2000 times per
    interval)."""
    flat = np.sort(np.asarray(x, dtype=np.float64).ravel())
    cut = int(0.25 * flat.size)
    return float(flat[cut:flat.size - cut].mean())


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) + ½ P(X = Y), X a seed of one method and Y of the other on the same episode,
    averaged over the episodes: rliable's ``metrics.probability_of_improvement`` (a
    Mann-Whitney U per episode over the seeds, divided by the pairs), vectorised (rliable's
    calls scipy once per episode per bootstrap replicate: ~60 s a comparison here; this one the
    same to 1e-12, ``tests/test_downstream_stats.py``)."""
    pairs = x[:, None, :] - y[None, :, :]
    return float(np.mean((pairs > 0).mean(axis=(0, 1)) + 0.5 * (pairs == 0).mean(axis=(0, 1))))


def compare(x, y, seed: int = 0) -> dict[str, Any]:
    """P(X > Y) of two methods' score matrices on one task (rliable's probability of
    improvement, ties counting half) with its 95 % stratified bootstrap interval. The two
    need the same number of episodes (the same held-out episodes)."""
    library, _ = _rliable()
    a, b = _matrix(x), _matrix(y)
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"compare needs the same episodes: {a.shape[1]} against {b.shape[1]}")
    points, intervals = _bootstrap(library, {"pair": [a, b]}, probability_of_improvement, seed)
    low, high = np.asarray(intervals["pair"], dtype=np.float64).ravel()[:2]
    return {"p_improvement": float(np.asarray(points["pair"]).ravel()[0]),
            "ci": [float(low), float(high)]}


def verdict(a: str, b: str, stats: dict[str, dict[str, Any]], key: str = "iqm_ci") -> str:
    """"A > B" or "B > A" where the two intervals do not overlap, else "A ≈ B (tie)"."""
    lo_a, hi_a = stats[a][key]
    lo_b, hi_b = stats[b][key]
    if lo_a > hi_b:
        return f"{a} > {b}"
    if lo_b > hi_a:
        return f"{b} > {a}"
    return f"{a} ≈ {b} (tie: the intervals overlap)"


#: the master modes and the baselines a method name ends with (``FAMILY-KIND``)
MODES = ("latent-flat", "select", "weights", "latent", "grid")
BASELINE_KINDS = ("best-primitive", "random", "latent-oracle", "oracle")


def split_method(name: str) -> tuple[str | None, str | None]:
    """``lts-spread-latent`` -> ``("lts-spread", "latent")``, ``diayn-oracle`` -> ``("diayn",
    "oracle")``; ``sac`` (or a name of neither form) -> ``(None, None)``."""
    for kind in (*MODES, *BASELINE_KINDS):
        if name.endswith(f"-{kind}") and len(name) > len(kind) + 1:
            return name[:-len(kind) - 1], kind
    return None, None


def ordered_families(methods) -> list[str]:
    """The library families the method names drive: lts, diayn, then any variant by name."""
    found = {f for f, _ in map(split_method, methods) if f is not None}
    return sorted(found, key=lambda f: (f not in ("lts", "diayn"), f != "lts", f))


def pairs_for(methods) -> list[tuple[str, str]]:
    """The paired comparisons of a task, over the families its methods drive (``best-F`` is
    family F's master chosen on validation): each best master against SAC from scratch, LTS
    against DIAYN, a variant family against its base, ``lts-latent`` against ``lts-select``
    (transitional skills against primitives alone), each best master against its family's
    scripted oracles (of primitives; of latents, for LTS)."""
    families = ordered_families(methods)
    pairs = [(f"best-{f}", "sac") for f in families]
    pairs.append(("best-lts", "best-diayn"))
    pairs += [(f"best-{f}", f"best-{f.split('-')[0]}") for f in families if "-" in f]
    pairs.append(("lts-latent", "lts-select"))
    pairs += [(f"best-{f}", f"{f}-oracle") for f in families]
    pairs += [(f"best-{f}", f"{f}-latent-oracle") for f in families]
    return pairs


def score_matrix(m: dict[str, Any]) -> np.ndarray:
    """A method's (seeds, episodes) held-out successes at the budget; a report row without
    per-episode figures (an older report) gives (seeds, 1) of its per-seed means."""
    if m.get("episode_success") and all(m["episode_success"]):
        return np.asarray(m["episode_success"], dtype=np.float64)
    return np.asarray(m["success"], dtype=np.float64)[:, None]


def best_master(methods: dict[str, dict], library: str) -> str | None:
    """The master of family ``library`` with the highest mean validation success over its seeds (the
    first in the report's order on a tie); None where no master of it has validation
    figures."""
    named = [k for k, m in methods.items() if split_method(k)[0] == library
             and split_method(k)[1] in MODES and m.get("validation_success")
             and None not in m["validation_success"]]
    return max(named, key=lambda k: float(np.mean(methods[k]["validation_success"])),
               default=None)


def analyse(methods: dict[str, dict], seed: int = 0) -> dict[str, Any]:
    """One task's statistics: each method's IQM and intervals are written into its row
    (``iqm``, ``iqm_interval95``, ``success_interval95``: stratified bootstrap over seeds and
    episodes); returns ``{"best": {library: method}, "comparisons": [...]}``, a comparison
    ``{"a", "b", "methods", "a_mean", "b_mean", "p_improvement", "ci", "verdict"}`` with the
    verdict on the mean's intervals; last, each best master against SAC at its whole cost
    (``"b": "sac@STEPS"``, with ``"b_steps"`` and SAC's ``"b_interval95"`` there)."""
    matrices = {name: score_matrix(m) for name, m in methods.items()}
    found = estimates(matrices, seed)
    for name, m in methods.items():
        m["iqm"] = found[name]["iqm"]
        m["iqm_interval95"] = found[name]["iqm_ci"]
        m["success_interval95"] = found[name]["mean_ci"]
    families = dict.fromkeys(f for f, _ in map(split_method, methods) if f is not None)
    best = {f: b for f in families if (b := best_master(methods, f)) is not None}
    comparisons = []
    for a, b in pairs_for(methods):
        name_a, name_b = (best.get(x[5:]) if x.startswith("best-") else x for x in (a, b))
        if name_a == name_b:
            continue
        if name_a not in methods or name_b not in methods:
            continue
        x, y = matrices[name_a], matrices[name_b]
        if x.shape[1] != y.shape[1]:
            continue  # not the same held-out episodes (an older report joined)
        poi = compare(x, y, seed)
        comparisons.append({"a": a, "b": b, "methods": [name_a, name_b],
                            "a_mean": found[name_a]["mean"], "b_mean": found[name_b]["mean"],
                            **poi, "verdict": verdict(name_a, name_b, found, "mean_ci")})
    comparisons += _at_whole_cost(methods, best, matrices, found, seed)
    return {"best": best, "comparisons": comparisons}


def at_whole_cost(comparisons, a: str) -> dict[str, Any] | None:
    """The comparison of ``a`` (``best-FAMILY``) against SAC at its whole cost, if any."""
    return next((c for c in comparisons if c["a"] == a and "b_steps" in c), None)


def _at_whole_cost(methods: dict[str, dict], best: dict[str, str],
                   matrices: dict[str, np.ndarray], found: dict[str, dict],
                   seed: int) -> list[dict[str, Any]]:
    """Each family's best master at the budget against SAC from scratch trained to the
    master's whole cost (its library's pretraining plus the budget), where SAC trained as far
    (``episode_success_past_budget``: a checkpoint at that total or past it) on the same
    held-out episodes of every seed."""
    past = (methods.get("sac") or {}).get("episode_success_past_budget")
    if not past:
        return []
    found_here = []
    for family, name in best.items():
        m = methods[name]
        total = (m.get("pretrain_steps") or 0) + (m.get("budget_steps") or 0)
        at = next((i for i, steps in enumerate(past["steps"]) if steps >= total), None)
        if at is None or not all(past["success"][at]):
            continue
        y = np.asarray(past["success"][at], dtype=np.float64)
        x = matrices[name]
        if y.ndim != 2 or x.shape[1] != y.shape[1]:
            continue
        stats = {name: found[name], "sac": estimates({"sac": y}, seed)["sac"]}
        found_here.append({"a": f"best-{family}", "b": f"sac@{past['steps'][at] // 1000}k",
                           "b_steps": past["steps"][at], "methods": [name, "sac"],
                           "a_mean": found[name]["mean"], "b_mean": stats["sac"]["mean"],
                           "b_interval95": stats["sac"]["mean_ci"], **compare(x, y, seed),
                           "verdict": verdict(name, "sac", stats, "mean_ci")})
    return found_here
