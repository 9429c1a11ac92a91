"""The spectral-clustering judge of the Table 1 protocol.

References (segments of each primitive skill run alone) and the segments to judge are clustered
together by sklearn ``SpectralClustering`` on a sparse k-nearest-neighbours affinity (memory
grows with n·k, not n²), features standardised by the references' mean and std, into
``N + n_other`` clusters. A cluster maps to the skill holding the majority of its references
if it holds at least ``min_reference_share`` of that skill's references; otherwise to -1 (no
skill). A skill may own several clusters: forcing N + 1 clusters on N well-separated skills
splits one of them, and a one-to-one matching would then fail half of it.
"""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.cluster import SpectralClustering

__all__ = ["NO_SKILL", "SpectralJudge"]

NO_SKILL = -1


class SpectralJudge:
    """Labels segments with the skill whose references they cluster with (-1: none)."""

    def __init__(self, n_skills: int, n_other: int = 1, random_state: int = 0,
                 n_neighbors: int = 20, min_reference_share: float = 0.1):
        if n_skills < 2:
            raise ValueError(f"n_skills must be >= 2, got {n_skills}")
        if n_other < 0 or n_neighbors < 1 or not 0 < min_reference_share <= 1:
            raise ValueError(f"bad judge settings: n_other={n_other}, n_neighbors={n_neighbors}, "
                             f"min_reference_share={min_reference_share}")
        self.n_skills, self.n_other = int(n_skills), int(n_other)
        self.random_state, self.n_neighbors = int(random_state), int(n_neighbors)
        self.min_reference_share = float(min_reference_share)
        self.purity: float | None = None
        self.cluster_to_skill: np.ndarray | None = None

    def fit(self, reference_features: np.ndarray, reference_labels: np.ndarray) -> SpectralJudge:
        """Keep the references (n, d) and their skill labels (n,); purity of them alone."""
        x = np.asarray(reference_features, dtype=np.float64)
        y = np.asarray(reference_labels)
        if x.ndim != 2 or y.shape != (len(x),):
            raise ValueError(f"references must be (n, d) with labels (n,), got {x.shape}, {y.shape}")
        missing = sorted(set(range(self.n_skills)) - set(y.tolist()))
        if missing:
            raise ValueError(f"no references for skills {missing}")
        if y.min() < 0 or y.max() >= self.n_skills:
            raise ValueError(f"reference labels must lie in 0..{self.n_skills - 1}")
        self.mean_ = x.mean(axis=0)
        self.scale_ = np.where(x.std(axis=0) > 1e-12, x.std(axis=0), 1.0)
        self.references_, self.reference_labels_ = x, y
        self.label(np.zeros((0, x.shape[1])))
        return self

    def _cluster(self, x: np.ndarray) -> np.ndarray:
        n_clusters = self.n_skills + self.n_other
        model = SpectralClustering(
            n_clusters=n_clusters, affinity="nearest_neighbors",
            n_neighbors=min(self.n_neighbors, len(x) - 1), assign_labels="cluster_qr",
            random_state=self.random_state, n_jobs=1,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "graph is not fully connected" on separated blobs
            return model.fit_predict(x)

    def label(self, features: np.ndarray) -> np.ndarray:
        """Skill index of each segment (m, d), -1 where its cluster belongs to no skill."""
        if not hasattr(self, "references_"):
            raise RuntimeError("fit the judge on references first")
        f = np.asarray(features, dtype=np.float64).reshape(-1, self.references_.shape[1])
        x = (np.concatenate([self.references_, f]) - self.mean_) / self.scale_
        clusters = self._cluster(x)
        n_ref = len(self.references_)
        ref_clusters = clusters[:n_ref]
        n_clusters = self.n_skills + self.n_other
        counts = np.zeros((n_clusters, self.n_skills), dtype=np.int64)
        np.add.at(counts, (ref_clusters, self.reference_labels_), 1)
        per_skill = np.bincount(self.reference_labels_, minlength=self.n_skills)
        mapping = np.full(n_clusters, NO_SKILL)
        for c in range(n_clusters):
            if counts[c].sum() == 0:
                continue
            skill = int(np.argmax(counts[c]))
            if counts[c, skill] >= self.min_reference_share * per_skill[skill]:
                mapping[c] = skill
        self.cluster_to_skill = mapping
        self.purity = float(np.mean(mapping[ref_clusters] == self.reference_labels_))
        return mapping[clusters[n_ref:]]
