"""Controllers behind one interface: ``reset(task)`` then ``act(meta_obs) -> meta_action``.

Schedules follow the Table 1 protocol of DESIGN.md, at the meta env's decision points (one
decision per ``hold`` base steps). The ramp has ``D = (horizon - window) // hold`` decisions, so
it ends at base step D·hold <= horizon - window, before the ending window starts; from decision
D on, the target primitive runs alone, through the whole ending window. Both smooth controllers
share one progress ``a_m = (m + 1) / (D + 1)`` for decisions m < D and ``a_m = 1`` from D on,
so LTS and DIAYN get the same time on target:

- LTS-smooth (latent mode): k_m = clip(round(a_m·K), 1, K - 1) during the ramp, the transitional
  latents z_{i,j,1} … z_{i,j,K-1} in order and spread evenly; ω_j (k = K) from decision D.
  (Default protocol: horizon 500, window 100, hold 50 -> D = 8, k = 1, 2, 3, 4, 6, 7, 8, 9.)
- DIAYN-smooth (weights mode): w_m = (1 - a_m)·e_i + a_m·e_j, e_j from decision D.
- LTS-random: (i, j, k) with k uniform in 1..K-1 per decision, transitional latents only (the
  paper: "randomly choose transitional skills between two primitive skills").
- DIAYN-random: w ~ Dirichlet(1) per decision.

Weights are emitted as logits ``log w`` (floored at ``WEIGHT_FLOOR``), which the env softmaxes
back to w.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from meta.envs import MODES
from meta.tasks import Task
from skilllib.errors import InvalidInputError

__all__ = ["Controller", "MasterController", "RandomController", "SmoothController",
           "weights_to_logits"]

WEIGHT_FLOOR = 1e-6


def weights_to_logits(w: np.ndarray) -> np.ndarray:
    """Logits whose softmax is ``w`` up to ``WEIGHT_FLOOR``."""
    return np.log(np.maximum(np.asarray(w, dtype=np.float64), WEIGHT_FLOOR)).astype(np.float32)


class Controller:
    """The interface: ``reset(task)`` at the start of a meta episode, ``act`` per decision."""

    def __init__(self, mode: str, n_skills: int, K: int = 10):
        if mode not in MODES:
            raise InvalidInputError(f"unknown mode {mode!r}; known: {', '.join(MODES)}")
        self.mode, self.n, self.K = mode, int(n_skills), int(K)
        self.start, self.target = 0, 1
        self.decision = 0

    def reset(self, task: Task | None = None) -> None:
        """Start a meta episode for ``task`` (its start and target, where it has them)."""
        self.start = int(getattr(task, "start", 0))
        self.target = int(getattr(task, "target", 1 % self.n))
        self.decision = 0

    def act(self, meta_obs: np.ndarray) -> np.ndarray:
        action = self._act(np.asarray(meta_obs, dtype=np.float32))
        self.decision += 1
        return action

    def _act(self, meta_obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class RandomController(Controller):
    """Random decisions: k uniform in 1..K-1 on the path start -> target, or Dirichlet(1)."""

    def __init__(self, mode: str, n_skills: int, K: int = 10, seed: int | None = None):
        super().__init__(mode, n_skills, K)
        self.rng = np.random.default_rng(seed)

    def _act(self, meta_obs: np.ndarray) -> np.ndarray:
        if self.mode in ("latent", "path"):
            k = self.rng.integers(1, self.K) if self.K > 1 else 0
            if self.mode == "path":
                return np.array([k], np.int64)
            return np.array([self.start, self.target, k], np.int64)
        return weights_to_logits(self.rng.dirichlet(np.ones(self.n)))


class SmoothController(Controller):
    """The scripted transition start -> target of the Table 1 protocol (see module doc)."""

    def __init__(self, mode: str, n_skills: int, K: int = 10, hold: int = 50,
                 horizon: int = 500, window: int = 100):
        super().__init__(mode, n_skills, K)
        if not 0 < window < horizon:
            raise InvalidInputError(f"window={window} must lie in (0, horizon={horizon})")
        if hold <= 0:
            raise InvalidInputError(f"hold must be > 0, got {hold}")
        self.hold, self.horizon, self.window = int(hold), int(horizon), int(window)
        self.ramp_decisions = (self.horizon - self.window) // self.hold

    @property
    def target_step(self) -> int:
        """The base step (after the warmup) from which the target primitive runs alone."""
        return self.ramp_decisions * self.hold

    def schedule(self, decision: int) -> tuple[int, float]:
        """``(k, a)`` of one decision: the latent step and the weight on the target."""
        d = self.ramp_decisions
        if decision >= d:
            return self.K, 1.0
        a = (decision + 1) / (d + 1)
        return int(np.clip(round(a * self.K), 1, max(1, self.K - 1))), float(a)

    def _act(self, meta_obs: np.ndarray) -> np.ndarray:
        k, a = self.schedule(self.decision)
        if self.mode == "path":
            return np.array([k], np.int64)
        if self.mode == "latent":
            return np.array([self.start, self.target, k], np.int64)
        w = np.zeros(self.n)
        w[self.start] += 1.0 - a
        w[self.target] += a
        return weights_to_logits(w)


class MasterController(Controller):
    """A trained PPO meta-policy run from its ONNX export with onnxruntime."""

    def __init__(self, policy: bytes, mode: str, n_skills: int, K: int = 10,
                 manifest: dict[str, Any] | None = None, threads: int = 1):
        super().__init__(mode, n_skills, K)
        import onnxruntime as ort

        from skilllib.runtime import session_options

        self.manifest = manifest or {}
        self.session = ort.InferenceSession(policy, session_options(threads, 1),
                                            providers=["CPUExecutionProvider"])
        self.obs_dim = int(self.session.get_inputs()[0].shape[1])

    def _act(self, meta_obs: np.ndarray) -> np.ndarray:
        if meta_obs.shape[-1] != self.obs_dim:
            raise InvalidInputError(f"meta observation has {meta_obs.shape[-1]} entries, the policy "
                                    f"takes {self.obs_dim}")
        return self.act_batch(meta_obs[None])[0]

    def act_batch(self, meta_obs: np.ndarray) -> np.ndarray:
        """Deterministic actions for a batch of meta observations (B, obs_dim)."""
        return self.session.run(None, {"obs": np.asarray(meta_obs, np.float32)})[0]
