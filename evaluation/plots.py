"""The report's figures, drawn from a report dict alone (so ``--from report.json`` can redraw).

- ``skills_boxplot.png``: per-skill feature box plots (paper Fig. 2)
- ``smooth_transition.png``: the feature over time along a smooth transition (Fig. 3)
- ``transition_curves.png``: mean feature along ω_i -> ω_j, LTS vs DIAYN (Fig. 5)
- ``transition_shares.png``: the discriminator's share q(ω_j) / (q(ω_i) + q(ω_j)) along
  k = 0..K, mean and spread over every pair, LTS beside DIAYN, with the ideal diagonal k/K
- ``tsne.png``: 2-D t-SNE of primitive states coloured by skill, transitions drawn over (Fig. 8)

:func:`master_curves` draws shipped masters' learning curves (from their manifests).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["draw_all", "master_curves"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _feature_name(report: dict, alg: str) -> str:
    names = report["libraries"][alg].get("feature_names") or ["feature"]
    return names[0]


def skills_boxplot(report: dict, path: Path) -> None:
    """Each primitive's visited feature values, a row per feature dim (the judge's features:
    e.g. CartPole's primitives share the pole angle and differ in the cart position)."""
    plt = _pyplot()
    algs = list(report["diversity"])
    dims = max(np.asarray(v).shape[1] for alg in algs
               for v in report["diversity"][alg]["feature_values"])
    fig, axes = plt.subplots(dims, len(algs), figsize=(4.5 * len(algs), 3.0 * dims),
                             squeeze=False)
    for col, alg in enumerate(algs):
        names = report["libraries"][alg].get("feature_names") or []
        for row in range(dims):
            ax = axes[row][col]
            values = [np.asarray(v)[:, row] for v in report["diversity"][alg]["feature_values"]
                      if np.asarray(v).shape[1] > row]
            ax.boxplot(values)
            ax.set_xticks(range(1, len(values) + 1), [f"ω{i}" for i in range(len(values))])
            ax.set_title(f"{alg.upper()} primitives")
            ax.set_ylabel(names[row] if row < len(names) else f"feature {row}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def smooth_transition(report: dict, path: Path) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for record in report["records"]:
        if record["controller"] == "smooth" and "feature_trace" in record:
            if (record["start"], record["target"]) != (0, 1):
                continue
            trace = np.asarray(record["feature_trace"])[:, 0]  # every second base step
            ax.plot(2 * np.arange(len(trace)), trace, label=f"{record['algorithm'].upper()} ω0→ω1")
    ax.set_xlabel("base step under the controller")
    ax.set_ylabel(_feature_name(report, next(iter(report["libraries"]))))
    ax.set_title("feature along a smooth transition")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def transition_curves(report: dict, path: Path) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for alg, curves in report["transition_curves"].items():
        if curves:
            curve = np.asarray(curves[0]["curve"])[:, 0]
            k = np.linspace(0, 1, len(curve))
            ax.plot(k, curve, marker="o", label=f"{alg.upper()} ω{curves[0]['start']}→"
                                                f"ω{curves[0]['target']}")
    ax.set_xlabel("mix k/K")
    ax.set_ylabel(_feature_name(report, next(iter(report["libraries"]))))
    ax.set_title("transition curves")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def transition_shares(report: dict, path: Path) -> None:
    plt = _pyplot()
    shares = report.get("transition_shares", {})
    algs = [a for a in ("lts", "diayn") if a in shares]
    fig, axes = plt.subplots(1, max(1, len(algs)), figsize=(4.5 * max(1, len(algs)), 3.8),
                             squeeze=False, sharey=True)
    for ax, alg in zip(axes[0], algs):
        curves = np.asarray([p["shares"] for p in shares[alg]["pairs"].values()])
        k = np.arange(curves.shape[1]) / (curves.shape[1] - 1)
        ax.plot(k, k, color="gray", linestyle="--", label="ideal k/K")
        ax.fill_between(k, curves.min(axis=0), curves.max(axis=0), alpha=0.25,
                        label="range over pairs")
        ax.plot(k, curves.mean(axis=0), marker="o", label="mean over pairs")
        ax.set_title(f"{alg.upper()}: calibration {shares[alg]['calibration_error']:.2f}, "
                     f"jump {shares[alg]['largest_jump']:.2f}", fontsize=9)
        ax.set_xlabel("latent z_{i,j,k}: k/K")
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("q(ω_j) / (q(ω_i) + q(ω_j))")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def tsne(report: dict, path: Path) -> None:
    from sklearn.manifold import TSNE

    plt = _pyplot()
    algs = list(report["tsne_states"])
    fig, axes = plt.subplots(1, len(algs), figsize=(5 * len(algs), 4.5), squeeze=False)
    for ax, alg in zip(axes[0], algs):
        groups = [np.asarray(s) for s in report["tsne_states"][alg]]
        traces = [np.asarray(r["state_trace"]) for r in report["records"]
                  if r["algorithm"] == alg and r["controller"] == "smooth" and "state_trace" in r]
        traces = traces[:2]
        points = np.concatenate(groups + traces)
        embedded = TSNE(n_components=2, perplexity=min(30, len(points) - 1), random_state=0,
                        init="pca").fit_transform(points)
        offset = 0
        for i, g in enumerate(groups):
            ax.scatter(*embedded[offset:offset + len(g)].T, s=6, label=f"ω{i}")
            offset += len(g)
        for t in traces:
            xy = embedded[offset:offset + len(t)]
            ax.plot(*xy.T, color="black", linewidth=0.6, alpha=0.6)
            ax.scatter(*xy[0], marker="^", color="black", s=40)
            ax.scatter(*xy[-1], marker="*", color="black", s=80)
            offset += len(t)
        ax.set_title(f"{alg.upper()} states (t-SNE); smooth transitions ▲ start, ★ end")
        ax.legend(markerscale=2, fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


FIGURES = {
    "skills_boxplot.png": skills_boxplot,
    "smooth_transition.png": smooth_transition,
    "transition_curves.png": transition_curves,
    "transition_shares.png": transition_shares,
    "tsne.png": tsne,
}


def draw_all(report: dict[str, Any], out_dir: Path, prefix: str = "") -> list[str]:
    """Draw every figure of one env's report into ``out_dir``; returns the file names."""
    names = []
    for name, draw in FIGURES.items():
        target = Path(out_dir) / f"{prefix}{name}"
        draw(report, target)
        names.append(target.name)
    return names


def master_curves(masters: dict[str, dict], path: Path) -> None:
    """Mean final target posterior (held-out evaluation episodes) against decisions trained,
    one line per master; ``masters`` maps a label to a meta manifest (``training.curve``), and
    each label gets its held-out Table 1 success beside smooth's in the legend."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for label, manifest in masters.items():
        curve = manifest["training"]["curve"]
        m = manifest.get("metrics", {})
        note = (f" (Table 1 {m['success_pct']:.0f}% vs smooth {m['smooth_success_pct']:.0f}%)"
                if "success_pct" in m else "")
        ax.plot([p["decisions"] for p in curve],
                [p["mean_final_target_posterior"] for p in curve], marker="o", ms=3,
                label=label + note)
    ax.set_xlabel("decisions trained")
    ax.set_ylabel("final q(target), held-out episodes")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
