"""Skill latents: primitive one-hots, transitional mixtures and the paths between them.

A primitive skill is the one-hot ``ω_i`` in R^N. The transitional latent between ``ω_i`` and
``ω_j`` is ``z_{i,j,k} = (1 - k/K)·ω_i + (k/K)·ω_j`` (paper eq. 15-16); every valid latent lies on
the probability simplex with at most two non-zero entries. All arrays are numpy float32.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from skilllib.errors import InvalidInputError

__all__ = [
    "LatentTable",
    "check_latent",
    "is_latent",
    "path",
    "primitive",
    "sample_latent",
    "sample_latents",
    "transition",
    "validate_mixes",
]

SIMPLEX_ATOL = 1e-5


def _check_n(n: int) -> None:
    if int(n) != n or n < 2:
        raise InvalidInputError(f"number of skills n must be an integer >= 2, got {n!r}")


def _check_index(name: str, i: int, n: int) -> None:
    if int(i) != i or not 0 <= i < n:
        raise InvalidInputError(f"skill index {name}={i!r} is out of range for n={n}")


def primitive(i: int, n: int) -> np.ndarray:
    """The one-hot latent ``ω_i`` of primitive skill ``i`` among ``n``."""
    _check_n(n)
    _check_index("i", i, n)
    z = np.zeros(n, dtype=np.float32)
    z[int(i)] = 1.0
    return z


def transition(i: int, j: int, k: int, K: int, n: int) -> np.ndarray:
    """The transitional latent ``z_{i,j,k} = (1 - k/K)·ω_i + (k/K)·ω_j`` (paper eq. 15).

    ``k = 0`` is ``ω_i`` and ``k = K`` is ``ω_j``; ``i == j`` gives ``ω_i`` for every ``k``.
    """
    _check_n(n)
    _check_index("i", i, n)
    _check_index("j", j, n)
    if int(K) != K or K < 1:
        raise InvalidInputError(f"K must be an integer >= 1, got {K!r}")
    if int(k) != k or not 0 <= k <= K:
        raise InvalidInputError(f"k={k!r} must be an integer in 0..K={K}")
    m = np.float32(k) / np.float32(K)
    z = np.zeros(n, dtype=np.float32)
    z[int(i)] += np.float32(1.0) - m
    z[int(j)] += m
    return z


def path(i: int, j: int, K: int, n: int) -> np.ndarray:
    """The (K+1)×n path matrix ``Z+_{i,j}``: row k is ``z_{i,j,k}`` (paper eq. 15)."""
    return np.stack([transition(i, j, k, K, n) for k in range(int(K) + 1)])


def validate_mixes(mixes: Sequence[float]) -> tuple[float, ...]:
    """Return ``mixes`` as a tuple after checking each lies in the open interval (0, 1)."""
    out = tuple(float(m) for m in mixes)
    if not out:
        raise InvalidInputError("mixes must contain at least one value in (0, 1)")
    for m in out:
        if not (0.0 < m < 1.0):
            raise InvalidInputError(f"mix {m!r} is outside the open interval (0, 1)")
    return out


def sample_latent(
    rng: np.random.Generator,
    n: int,
    p_transition: float,
    mixes: Sequence[float] = (0.25, 0.5, 0.75),
) -> np.ndarray:
    """Draw one latent from the training distribution ``p_z``.

    ``i ~ Uniform{0..n-1}``; with probability ``p_transition`` draw ``j != i`` uniformly and a mix
    ``m`` from ``mixes`` and return ``(1 - m)·ω_i + m·ω_j``; otherwise return ``ω_i``.
    """
    _check_n(n)
    if not 0.0 <= p_transition <= 1.0:
        raise InvalidInputError(f"p_transition={p_transition!r} must lie in [0, 1]")
    mixes = validate_mixes(mixes)
    i = int(rng.integers(n))
    z = np.zeros(n, dtype=np.float32)
    if rng.random() < p_transition:
        j = int(rng.integers(n - 1))
        j += j >= i
        m = np.float32(mixes[int(rng.integers(len(mixes)))])
        z[i] = np.float32(1.0) - m
        z[j] = m
    else:
        z[i] = 1.0
    return z


def check_latent(z: np.ndarray, n: int | None = None, atol: float = SIMPLEX_ATOL) -> None:
    """Raise ``ValueError`` unless ``z`` (shape (n,) or (B, n)) holds valid skill codes.

    Valid: finite, on the probability simplex (non-negative, summing to 1 within ``atol``), with
    at most two non-zero entries.
    """
    z = np.asarray(z)
    if z.ndim not in (1, 2):
        raise InvalidInputError(f"a latent must have shape (n,) or (B, n), got shape {z.shape}")
    if n is not None and z.shape[-1] != n:
        raise InvalidInputError(f"a latent must have {n} entries, got {z.shape[-1]}")
    if not np.issubdtype(z.dtype, np.floating):
        raise InvalidInputError(f"a latent must be floating point, got dtype {z.dtype}")
    rows = z.reshape(-1, z.shape[-1])
    if not np.all(np.isfinite(rows)):
        raise InvalidInputError("a latent contains NaN or inf")
    if np.any(rows < -atol):
        raise InvalidInputError(f"a latent has a negative entry: min {rows.min():.6g}")
    sums = rows.sum(axis=1)
    bad = np.flatnonzero(np.abs(sums - 1.0) > atol)
    if bad.size:
        raise InvalidInputError(f"latent row {int(bad[0])} sums to {sums[bad[0]]:.6g}, not 1")
    nonzero = (rows > atol).sum(axis=1)
    bad = np.flatnonzero(nonzero > 2)
    if bad.size:
        raise InvalidInputError(
            f"latent row {int(bad[0])} has {int(nonzero[bad[0]])} non-zero entries; at most 2"
        )


def is_latent(z: np.ndarray, n: int | None = None, atol: float = SIMPLEX_ATOL) -> bool:
    """True when ``z`` passes :func:`check_latent`."""
    try:
        check_latent(z, n, atol)
    except ValueError:
        return False
    return True


def sample_latents(
    rng: np.random.Generator,
    size: int,
    n: int,
    p_transition: float,
    mixes: Sequence[float] = (0.25, 0.5, 0.75),
) -> np.ndarray:
    """Draw ``size`` latents from ``p_z`` at once, a (size, n) float32 array.

    The same distribution as :func:`sample_latent`; a caller drawing often builds the
    :class:`LatentTable` once.
    """
    return LatentTable(n, p_transition, mixes).draw(rng, size)


class LatentTable:
    """``p_z`` as the table of its distinct latents, for drawing many at once.

    The rows are the ``n`` primitives, then ``(1 - m)·ω_i + m·ω_j`` for every ordered pair
    ``i != j`` and every mix ``m`` (``i`` major, then ``j``, then ``m``). ``p_z`` draws a primitive
    uniformly with probability ``1 - p_transition`` and otherwise ``(i, j, m)`` each uniformly
    (:func:`sample_latent`): a transitional row uniformly. So one uniform number per latent picks
    its row, and a draw is one generator call and one gather (hindsight relabelling draws a
    batch of latents on every gradient step). Arguments are checked once, here.

    The table holds ``n²(n - 1)·len(mixes)`` floats: above :attr:`MAX_FLOATS` (many skills) it
    is not built, and each drawn row is decoded into its latent instead (:meth:`decode`).
    """

    MAX_FLOATS = 1 << 20  # 4 MiB of float32: 4 skills and 3 mixes take 160 floats, 50 take 367,500

    def __init__(self, n: int, p_transition: float,
                 mixes: Sequence[float] = (0.25, 0.5, 0.75)):
        _check_n(n)
        if not 0.0 <= p_transition <= 1.0:
            raise InvalidInputError(f"p_transition={p_transition!r} must lie in [0, 1]")
        self.n = int(n)
        self.p_transition = float(p_transition)
        self.mixes = np.asarray(validate_mixes(mixes), dtype=np.float32)
        self.n_transitional = self.n * (self.n - 1) * len(self.mixes)
        self.n_rows = self.n + self.n_transitional
        # each row's upper cumulative probability, in float64; the last is infinite, so every
        # u < 1 picks a row however the sums round (a zero-probability row is never picked:
        # its upper bound equals the row's before it)
        p, t = self.p_transition, self.n_transitional
        self._upper = np.concatenate([(1.0 - p) * np.arange(1, self.n + 1) / self.n,
                                      (1.0 - p) + p * np.arange(1, t + 1) / t])
        self._upper[-1] = np.inf
        self.latents = (self.decode(np.arange(self.n_rows))
                        if self.n_rows * self.n <= self.MAX_FLOATS else None)

    def rows(self, u: np.ndarray) -> np.ndarray:
        """The table rows that uniforms ``u`` in [0, 1) pick (by the cumulative probabilities
        of the rows: ``(1 - p_transition) / n`` each primitive, ``p_transition /
        n_transitional`` each transitional one)."""
        return np.searchsorted(self._upper, u, side="right")

    def decode(self, rows: np.ndarray) -> np.ndarray:
        """The latents of table rows, computed (the values :func:`sample_latent` writes: ``1 -
        m`` at ``i``, ``m`` at ``j``, zeros elsewhere, in float32)."""
        rows = np.asarray(rows, dtype=np.int64)
        n, n_mixes = self.n, len(self.mixes)
        primitive = rows < n
        t = np.maximum(rows - n, 0)
        i = np.where(primitive, rows, t // ((n - 1) * n_mixes))
        j = (t // n_mixes) % (n - 1)
        j += j >= i
        m = np.where(primitive, np.float32(0.0), self.mixes[t % n_mixes])
        z = np.zeros((len(rows), n), dtype=np.float32)
        at = np.arange(len(rows))
        z[at, i] = np.float32(1.0) - m
        z[at, j] += m  # a primitive's j is another skill, and its m is 0
        return z

    def draw(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """``size`` latents from ``p_z``, a (size, n) float32 array (a fresh copy)."""
        rows = self.rows(rng.random(size))
        return self.decode(rows) if self.latents is None else self.latents[rows]
