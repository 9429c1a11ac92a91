"""The spectral-clustering judges of the Table 1 protocol.

:class:`SpectralJudge` (the default) is inductive: ``fit`` clusters the references alone
(segments of each primitive skill run alone) with sklearn ``SpectralClustering`` on a sparse
k-nearest-neighbours affinity into ``N + n_other`` clusters. Distances are measured in units of
a skill's own spread: each feature is centred by the references' mean and scaled by its pooled
within-skill std (a diagonal Fisher metric), so a feature that is the same noise for every
skill weighs no more than its noise, where scaling by its overall std would make it weigh as
much as the features that tell the skills apart. The clustering adds a seeded jitter of
``TIE_JITTER`` (a hundredth of a skill's own spread) to the references: a static skill's
references (nearly) coincide, and the k-NN graph that their float-level differences draw
(episodes settling 1e-5 apart) would otherwise split such a skill and merge two others; and
its k is at least ``min_reference_share`` of the smallest skill's references, so a group too
small to be mapped to a skill cannot be a component of its own and take a cluster. A cluster
maps to the skill holding the majority of its references if it holds at least
``min_reference_share`` of that skill's references, otherwise to -1; a skill may own several
clusters (forcing N + 1 clusters on N separated skills splits one). Purity, the share of
references whose cluster maps to their own skill, is fixed here, before any trial.

``label`` then judges each segment on its own: its ``n_neighbors`` nearest references vote with
their clusters' skills, and the winner needs ``vote_share`` of the votes; a segment whose mean
distance to those neighbours exceeds the ``outlier_quantile`` of the references' own
leave-one-out distances lies outside every skill and is -1 (no skill). One segment's label never
depends on the others, so a random ending that resembles no primitive fails.

:class:`TransductiveJudge` is the earlier protocol, kept as an ablation: references and the
segments to judge are clustered together, so labels (and purity) move with the trials.
"""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.cluster import SpectralClustering
from sklearn.neighbors import NearestNeighbors

from skilllib.errors import InvalidInputError

__all__ = ["JUDGES", "JUDGE_PROTOCOL", "NO_SKILL", "SpectralJudge", "TooFewReferences",
           "TransductiveJudge", "make_judge"]

NO_SKILL = -1
# recorded beside every judged figure; manifests without it were judged by protocol 1 (features
# scaled by their overall std, no tie-breaking jitter, k = n_neighbors), before round 4
JUDGE_PROTOCOL = 2
MIN_RADIUS = 1e-6  # in standardised feature units
TIE_JITTER = 1e-2  # in within-skill std units: finer structure than this is not a skill's
MAX_AMPLIFY = 1e3  # a feature's within-skill std counts as at least its overall std / this


class TooFewReferences(ValueError):
    """Fewer references than clusters: the library's skills barely run (a falling CartPole)."""


def _check_references(x: np.ndarray, y: np.ndarray, n_clusters: int, n_skills: int) -> None:
    if len(x) <= n_clusters and len(x) == len(y):
        raise TooFewReferences(f"the judge needs more than {n_clusters} references (one per "
                               f"cluster), got {len(x)}")
    if x.ndim != 2 or y.shape != (len(x),):
        raise InvalidInputError(f"references must be (n, d) with labels (n,), got {x.shape}, {y.shape}")
    if y.min() < 0 or y.max() >= n_skills:
        raise InvalidInputError(f"reference labels must lie in 0..{n_skills - 1}")


class _ClusteredReferences:
    """What both judges share: settings, standardisation and the cluster -> skill map."""

    def __init__(self, n_skills: int, n_other: int = 1, random_state: int = 0,
                 n_neighbors: int = 20, min_reference_share: float = 0.1):
        if n_skills < 2:
            raise InvalidInputError(f"n_skills must be >= 2, got {n_skills}")
        if n_other < 0 or n_neighbors < 1 or not 0 < min_reference_share <= 1:
            raise InvalidInputError(f"bad judge settings: n_other={n_other}, n_neighbors={n_neighbors}, "
                                    f"min_reference_share={min_reference_share}")
        self.n_skills, self.n_other = int(n_skills), int(n_other)
        self.random_state, self.n_neighbors = int(random_state), int(n_neighbors)
        self.min_reference_share = float(min_reference_share)
        self.purity: float | None = None
        self.cluster_to_skill: np.ndarray | None = None
        self.missing_skills: list[int] = []

    def _standardise_fit(self, x: np.ndarray, y: np.ndarray) -> None:
        _check_references(x, y, self.n_skills + self.n_other, self.n_skills)
        # a skill without references (its every episode ended early) can never be judged
        self.missing_skills = sorted(set(range(self.n_skills)) - set(y.tolist()))
        self.mean_ = x.mean(axis=0)
        std = x.std(axis=0)
        # pooled within-skill std: sqrt of the mean squared deviation from one's skill's mean
        skills = np.unique(y)
        centres = np.zeros((self.n_skills, x.shape[1]))
        centres[skills] = np.stack([x[y == s].mean(axis=0) for s in skills])
        within = np.sqrt(np.mean((x - centres[y]) ** 2, axis=0))
        scale = np.maximum(within, std / MAX_AMPLIFY)
        self.scale_ = np.where(scale > 1e-12, scale, 1.0)
        self.references_, self.reference_labels_ = x, y

    def _standardise(self, x: np.ndarray) -> np.ndarray:
        return (x - self.mean_) / self.scale_

    def _affinity_neighbors(self) -> int:
        """Neighbours per reference in the clustering's graph: ``n_neighbors``, or enough that
        a group of fewer than ``min_reference_share`` of a skill's references (a cluster too
        small to be mapped to it) cannot be a component of its own; with 40 episodes per
        primitive (400 references) two outlying episodes made one, took a cluster, and two
        skills had to share one."""
        smallest = int(np.bincount(self.reference_labels_)[
            np.unique(self.reference_labels_)].min())
        return max(self.n_neighbors, int(np.ceil(self.min_reference_share * smallest)))

    def _cluster(self, x: np.ndarray) -> np.ndarray:
        # ties between (nearly) coinciding rows broken at random, the same for the same seed
        x = x + np.random.default_rng(self.random_state).normal(scale=TIE_JITTER, size=x.shape)
        model = SpectralClustering(
            n_clusters=self.n_skills + self.n_other,
            affinity="nearest_neighbors",
            n_neighbors=min(self._affinity_neighbors(), len(x) - 1),
            assign_labels="cluster_qr", random_state=self.random_state, n_jobs=1,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "graph is not fully connected" on separated blobs
            return model.fit_predict(x)

    def _map_clusters(self, ref_clusters: np.ndarray) -> np.ndarray:
        """Cluster -> skill by majority of its references (-1 where no skill holds enough)."""
        n_clusters = int(ref_clusters.max()) + 1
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
        return mapping

    def _features(self, features: np.ndarray) -> np.ndarray:
        if not hasattr(self, "references_"):
            raise RuntimeError("fit the judge on references first")
        return np.asarray(features, dtype=np.float64).reshape(-1, self.references_.shape[1])


class SpectralJudge(_ClusteredReferences):
    """Inductive: clusters fixed on the references; each segment labelled by its neighbours."""

    kind = "inductive"

    def __init__(self, n_skills: int, n_other: int = 1, random_state: int = 0,
                 n_neighbors: int = 20, min_reference_share: float = 0.1,
                 vote_share: float = 0.8, outlier_quantile: float = 0.99):
        super().__init__(n_skills, n_other, random_state, n_neighbors, min_reference_share)
        if not 0.5 < vote_share <= 1 or not 0 < outlier_quantile <= 1:
            raise InvalidInputError(f"bad judge settings: vote_share={vote_share} must lie in (0.5, 1], "
                                    f"outlier_quantile={outlier_quantile} in (0, 1]")
        self.vote_share, self.outlier_quantile = float(vote_share), float(outlier_quantile)

    def fit(self, reference_features: np.ndarray, reference_labels: np.ndarray) -> SpectralJudge:
        """Cluster the references (n, d) of skills (n,) alone; fixes purity and the radius."""
        x = np.asarray(reference_features, dtype=np.float64)
        y = np.asarray(reference_labels)
        self._standardise_fit(x, y)
        z = self._standardise(x)
        self.reference_clusters_ = self._cluster(z)
        self.reference_skills_ = self._map_clusters(self.reference_clusters_)[
            self.reference_clusters_]
        self.k_ = min(self.n_neighbors, len(z) - 1)
        self.index_ = NearestNeighbors(n_neighbors=self.k_).fit(z)
        # leave-one-out: each reference's k nearest other references
        distances, _ = self.index_.kneighbors(z, n_neighbors=self.k_ + 1)
        self.reference_radius_ = distances[:, 1:].mean(axis=1)
        # floored: references of a static skill coincide, and float noise must not exile a
        # segment that sits exactly on them
        self.radius_ = max(float(np.quantile(self.reference_radius_, self.outlier_quantile)),
                           MIN_RADIUS)
        return self

    def label(self, features: np.ndarray) -> np.ndarray:
        """Skill index of each segment (m, d); -1 for no clear majority or too far away."""
        f = self._features(features)
        if len(f) == 0:
            return np.zeros(0, dtype=np.int64)
        distances, neighbours = self.index_.kneighbors(self._standardise(f))
        votes = self.reference_skills_[neighbours]  # (m, k) skills, -1 for unmapped clusters
        counts = np.stack([(votes == s).sum(axis=1) for s in range(self.n_skills)], axis=1)
        winner = counts.argmax(axis=1)
        clear = counts.max(axis=1) >= self.vote_share * self.k_
        near = distances.mean(axis=1) <= self.radius_
        return np.where(clear & near, winner, NO_SKILL).astype(np.int64)


class TransductiveJudge(_ClusteredReferences):
    """The ablation: references and segments clustered together; purity moves with them."""

    kind = "transductive"

    def fit(self, reference_features: np.ndarray, reference_labels: np.ndarray
            ) -> TransductiveJudge:
        """Keep the references (n, d) and their labels (n,); purity of them clustered alone."""
        x = np.asarray(reference_features, dtype=np.float64)
        y = np.asarray(reference_labels)
        self._standardise_fit(x, y)
        self.label(np.zeros((0, x.shape[1])))
        return self

    def label(self, features: np.ndarray) -> np.ndarray:
        """Cluster references and segments (m, d) together; a segment takes its cluster's skill."""
        f = self._features(features)
        x = self._standardise(np.concatenate([self.references_, f]))
        clusters = self._cluster(x)
        n_ref = len(self.references_)
        mapping = self._map_clusters(clusters[:n_ref])
        if len(mapping) <= clusters.max():  # a cluster of segments only
            mapping = np.concatenate([mapping, np.full(clusters.max() + 1 - len(mapping),
                                                       NO_SKILL)])
        return mapping[clusters[n_ref:]].astype(np.int64)


JUDGES = {"inductive": SpectralJudge, "transductive": TransductiveJudge}


def make_judge(kind: str, n_skills: int, random_state: int = 0, **settings):
    """A judge by name: ``inductive`` (default protocol) or ``transductive`` (ablation)."""
    if kind not in JUDGES:
        raise InvalidInputError(f"unknown judge {kind!r}; known: {', '.join(JUDGES)}")
    return JUDGES[kind](n_skills, random_state=random_state, **settings)
