"""Run a published skill set with numpy and onnxruntime alone (no torch, no pickle).

A :class:`SkillSet` holds one onnxruntime session for the policy and one for the discriminator,
takes batches (a single observation is accepted too), and checks every input before each run:
rank, size, dtype (float64 converted, integers refused), finiteness, and that z lies on the
probability simplex. Each error names the library, version and input.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import onnxruntime as ort

from skilllib.errors import InvalidInputError, ManifestError
from skilllib.latents import primitive, transition

__all__ = ["SkillSet", "session_options"]

SIMPLEX_ATOL = 1e-4
_F32 = np.dtype(np.float32)
# the smallest normal float32: any finite float32 times it is at most 4 in size, so a dot
# product with these weights is finite exactly when every entry is (inf stays inf, NaN NaN)
_TINY = np.float32(2.0 ** -126)
_LATENT_CACHE = 256  # latents made by SkillSet.latent whose checked rows are kept
_SMALL_Z = 64  # entries up to which a latent is checked in Python floats (a few µs)


def session_options(intra_op_threads: int = 1, inter_op_threads: int = 1) -> ort.SessionOptions:
    """CPU session options with explicit thread counts (0 lets onnxruntime choose)."""
    options = ort.SessionOptions()
    options.intra_op_num_threads = int(intra_op_threads)
    options.inter_op_num_threads = int(inter_op_threads)
    options.log_severity_level = 3
    return options


def _io(session: ort.InferenceSession) -> tuple[dict[str, list], dict[str, list]]:
    inputs = {x.name: list(x.shape) for x in session.get_inputs()}
    outputs = {x.name: list(x.shape) for x in session.get_outputs()}
    return inputs, outputs


class SkillSet:
    """N skills of one library version: ``act``, ``discriminate``, ``latent``, ``make_env``."""

    def __init__(
        self,
        manifest: dict[str, Any],
        policy: bytes,
        discriminator: bytes,
        intra_op_threads: int = 1,
        inter_op_threads: int = 1,
        seed: int | None = None,
    ):
        self.manifest = manifest
        self.name = manifest["name"]
        self.version = int(manifest["version"])
        options = session_options(intra_op_threads, inter_op_threads)
        providers = ["CPUExecutionProvider"]
        self._policy = ort.InferenceSession(policy, options, providers=providers)
        self._discriminator = ort.InferenceSession(discriminator, options, providers=providers)
        env = manifest["env"]
        self.obs_dim = int(env["observation_space"]["shape"][0])
        action = env["action_space"]
        self.discrete = action["type"] == "Discrete"
        self.act_dim = 1 if self.discrete else int(action["shape"][0])
        if not self.discrete:
            self._low = np.asarray(action["low"], dtype=np.float32)
            self._high = np.asarray(action["high"], dtype=np.float32)
        self.rng = np.random.default_rng(seed)
        # (bytes, dtype, shape, batch) of small latents that passed the checks -> float32 rows
        self._checked_z: dict[tuple, np.ndarray] = {}
        self._tiny: dict[int, np.ndarray] = {}  # size -> _TINY weights, for the finiteness test
        self._own_latents: dict[int, np.ndarray] = {}  # id -> a latent this set made
        self._latent_rows: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        self._env_spec = None
        self._check_models()

    def __repr__(self) -> str:
        return f"SkillSet({self.name!r}, version={self.version}, N={self.num_skills})"

    @property
    def label(self) -> str:
        """``name@version``, as errors name it."""
        return f"{self.name}@{self.version}"

    @property
    def num_skills(self) -> int:
        """The number N of primitive skills."""
        return int(self.manifest["N"])

    @property
    def K(self) -> int:
        """The default number of steps along a transition path."""
        return int(self.manifest["K"])

    def _check_models(self) -> None:
        n, obs_dim = self.num_skills, self.obs_dim
        inputs, outputs = _io(self._policy)
        expect_out = ["probs", "action"] if self.discrete else ["action", "mean", "log_std"]
        problems = []
        if set(inputs) != {"obs", "z"}:
            problems.append(f"policy inputs {sorted(inputs)} are not ['obs', 'z']")
        elif inputs["obs"][1:] != [obs_dim] or inputs["z"][1:] != [n]:
            problems.append(
                f"policy inputs obs {inputs['obs']}, z {inputs['z']} disagree with the "
                f"manifest's obs_dim={obs_dim}, N={n}"
            )
        if list(outputs) != expect_out:
            problems.append(f"policy outputs {list(outputs)} are not {expect_out}")
        else:
            width = outputs["probs" if self.discrete else "action"][1:]
            want = [int(self.manifest["env"]["action_space"]["n"])] if self.discrete else [
                self.act_dim
            ]
            if width != want:
                problems.append(f"policy output shape {width} disagrees with the action space {want}")
        d_inputs, d_outputs = _io(self._discriminator)
        if list(d_inputs) != ["obs"] or d_inputs["obs"][1:] != [obs_dim]:
            problems.append(f"discriminator inputs {d_inputs} disagree with obs_dim={obs_dim}")
        if list(d_outputs) != ["log_probs"] or d_outputs["log_probs"][1:] != [n]:
            problems.append(f"discriminator outputs {d_outputs} disagree with N={n}")
        if problems:
            raise ManifestError(f"{self.label}: " + "; ".join(problems))

    # -- input checks -------------------------------------------------------------------------
    # Every input is checked (dtype, rank, width, finiteness, z on the simplex), at a cost below
    # the inference's (bench/runtime_overhead.py): a C-contiguous float32 batch is used as it
    # is, finiteness is one dot product with tiny weights (see _TINY), and a latent made by
    # :meth:`latent` (read-only, owned by this set) is checked once and its rows reused.

    def _float_batch(self, value: Any, name: str, width: int, check_finite: bool = True
                     ) -> tuple[np.ndarray, bool]:
        array = value
        if not (type(array) is np.ndarray and array.dtype == _F32
                and array.flags.c_contiguous):
            array = np.asarray(value)
            if array.dtype.kind != "f":
                raise InvalidInputError(
                    f"{self.label}: input {name} must be floating point, got dtype {array.dtype}"
                )
            array = np.ascontiguousarray(array, dtype=np.float32)
        single = array.ndim == 1
        if single:
            array = array.reshape(1, -1)
        elif array.ndim != 2:
            raise InvalidInputError(
                f"{self.label}: input {name} must have rank 1 or 2, got shape {array.shape}"
            )
        if array.shape[1] != width:
            shape = array.shape[1:] if single else array.shape
            raise InvalidInputError(
                f"{self.label}: input {name} must have {width} columns, got shape {shape}"
            )
        if not check_finite:  # the caller checks it (a small latent, with its simplex test)
            return array, single
        if array.size <= _SMALL_Z:
            # a small batch (a master's one observation): summed in Python floats, which no
            # finite float32 entries can overflow; measured, a numpy reduction here makes the
            # onnxruntime call after it ~10 µs slower at batch 1, Python's arithmetic does not
            if not math.isfinite(sum(map(sum, array.tolist()))):
                raise InvalidInputError(f"{self.label}: input {name} contains NaN or inf")
            return array, single
        flat = array.ravel()
        weights = self._tiny.get(flat.size)
        if weights is None:
            if len(self._tiny) >= _LATENT_CACHE:
                self._tiny.clear()
            weights = self._tiny[flat.size] = np.full(flat.size, _TINY, dtype=np.float32)
        if not math.isfinite(flat.dot(weights)):
            raise InvalidInputError(f"{self.label}: input {name} contains NaN or inf")
        return array, single

    def _obs(self, obs: Any) -> tuple[np.ndarray, bool]:
        return self._float_batch(obs, "obs", self.obs_dim)

    def _z(self, z: Any, batch: int) -> np.ndarray:
        cached = self._latent_rows.get((id(z), batch))
        if cached is not None and cached[0] is z and not z.flags.writeable:
            return cached[1]  # made read-only by latent() and still so: its check holds
        # a master hands its own small latent every step: checked in Python floats, whose
        # few operations cost less than numpy's per-call overhead; a large batch in numpy
        if type(z) is np.ndarray and z.size <= _SMALL_Z and z.dtype.kind == "f" and (
                0 < z.ndim <= 2):
            return self._small_z(z, batch)
        small = np.size(z) <= _SMALL_Z
        array, _ = self._float_batch(z, "z", self.num_skills, check_finite=not small)
        if len(array) != batch and len(array) != 1:
            raise InvalidInputError(
                f"{self.label}: input z has {len(array)} rows but obs has {batch}"
            )
        bad = self._off_simplex_small(array) if small else self._off_simplex(array)
        if bad is not None:
            raise InvalidInputError(
                f"{self.label}: input z row {bad} is off the probability simplex: {array[bad]}"
            )
        if len(array) == 1 and batch != 1:
            array = np.repeat(array, batch, axis=0)
        if id(z) in self._own_latents:
            if len(self._latent_rows) >= _LATENT_CACHE:
                self._latent_rows.clear()
            self._latent_rows[id(z), batch] = (z, array)
        return array

    def _small_z(self, z: np.ndarray, batch: int) -> np.ndarray:
        """:meth:`_z` for a small 1-D or 2-D floating-point latent, every check in one Python
        pass over its rows (measured: numpy reductions here make the onnxruntime call after them
        ~10 µs slower at batch 1; Python's own arithmetic does not). A latent whose bytes (with
        its dtype and shape) passed before passes again without a check: a master hands a fresh
        array of the same few latents every step. A float32 latent of ``batch`` rows is fed as
        it is; any other, through the float32 rows kept for its bytes."""
        fits = z.ndim == 2 and len(z) == batch and z.dtype == _F32 and z.flags.c_contiguous
        key = (z.tobytes(), z.dtype.char, z.shape, batch, fits)
        kept = self._checked_z.get(key)
        if kept is not None:
            return z if fits else kept
        rows = z.tolist() if z.ndim == 2 else [z.tolist()]
        if len(rows[0]) != self.num_skills if rows else True:
            raise InvalidInputError(f"{self.label}: input z must have {self.num_skills} columns, "
                                    f"got shape {z.shape}")
        if len(rows) != batch and len(rows) != 1:
            raise InvalidInputError(f"{self.label}: input z has {len(rows)} rows but obs has "
                                    f"{batch}")
        for row, values in enumerate(rows):
            total = sum(values)
            if not math.isfinite(total):
                raise InvalidInputError(f"{self.label}: input z contains NaN or inf")
            if min(values) < -SIMPLEX_ATOL or abs(total - 1.0) > SIMPLEX_ATOL:
                raise InvalidInputError(f"{self.label}: input z row {row} is off the "
                                        f"probability simplex: {rows[row]}")
        if len(self._checked_z) >= _LATENT_CACHE:
            self._checked_z.clear()
        if fits:  # fed as it is: the cache only says these bytes passed
            self._checked_z[key] = z[:0]
            return z
        feed = np.array(rows * (batch if len(rows) == 1 else 1), dtype=np.float32)
        feed.setflags(write=False)
        self._checked_z[key] = feed
        return feed

    def _off_simplex_small(self, array: np.ndarray) -> int | None:
        """The first row off the simplex, or None; NaN or inf raise (checked here, not by
        ``_float_batch``: a float32 row's sum is finite exactly when every entry is)."""
        for row, values in enumerate(array.tolist()):
            total = sum(values)
            if not math.isfinite(total):
                raise InvalidInputError(f"{self.label}: input z contains NaN or inf")
            if min(values) < -SIMPLEX_ATOL or abs(total - 1.0) > SIMPLEX_ATOL:
                return row
        return None

    @staticmethod
    def _off_simplex(array: np.ndarray) -> int | None:
        """The first row off the simplex, or None (finiteness already checked; the sums in
        float64, which finite float32 entries cannot overflow)."""
        error = np.abs(array.sum(1, dtype=np.float64) - 1.0)
        if array.min() >= -SIMPLEX_ATOL and error.max() <= SIMPLEX_ATOL:
            return None
        bad = (array < -SIMPLEX_ATOL).any(1) | (error > SIMPLEX_ATOL)
        return int(np.flatnonzero(bad)[0])

    # -- running ------------------------------------------------------------------------------

    def act(self, obs: Any, z: Any, deterministic: bool = True) -> np.ndarray:
        """Actions for observations (B, obs_dim) under latents (B, N) or one latent (N,).

        Box envs: (B, act_dim) float32 within the env's bounds; Discrete: (B,) int64.
        ``deterministic=False`` samples from the policy with ``self.rng``.
        A single observation (obs_dim,) gives a single action.
        """
        obs, single = self._float_batch(obs, "obs", self.obs_dim)
        feed = {"obs": obs, "z": self._z(z, len(obs))}
        if deterministic:
            action = self._policy.run(["action"], feed)[0]
        elif self.discrete:
            probs = self._policy.run(["probs"], feed)[0]
            u = self.rng.random((len(probs), 1))
            action = np.minimum((probs.cumsum(1) < u).sum(1), probs.shape[1] - 1).astype(np.int64)
        else:
            mean, log_std = self._policy.run(["mean", "log_std"], feed)
            eps = self.rng.standard_normal(mean.shape).astype(np.float32)
            squashed = np.tanh(mean + np.exp(log_std) * eps)
            action = self._low + 0.5 * (squashed + 1.0) * (self._high - self._low)
        return action[0] if single else action

    def action_probs(self, obs: Any, z: Any) -> np.ndarray:
        """Discrete envs only: action probabilities (B, n_actions)."""
        if not self.discrete:
            raise InvalidInputError(f"{self.label}: action_probs needs a Discrete action space")
        obs, single = self._obs(obs)
        probs = self._policy.run(["probs"], {"obs": obs, "z": self._z(z, len(obs))})[0]
        return probs[0] if single else probs

    def discriminate(self, obs: Any) -> np.ndarray:
        """``log q_φ(ω_n | s)`` (B, N) for observations (B, obs_dim)."""
        obs, single = self._float_batch(obs, "obs", self.obs_dim)
        log_probs = self._discriminator.run(None, {"obs": obs})[0]
        return log_probs[0] if single else log_probs

    def latent(self, i: int, j: int | None = None, k: int = 0, K: int | None = None) -> np.ndarray:
        """``ω_i``, or ``z_{i,j,k}`` on the path ω_i -> ω_j with K steps (default: manifest K).

        The array is read-only: :meth:`act` checks it once and reuses its rows."""
        if j is None:
            z = primitive(i, self.num_skills)
        else:
            z = transition(i, j, k, self.K if K is None else K, self.num_skills)
        z.setflags(write=False)
        if len(self._own_latents) >= _LATENT_CACHE:
            self._own_latents.clear()
            self._latent_rows.clear()
        self._own_latents[id(z)] = z  # kept alive, so its id names no other array
        return z

    @property
    def env_spec(self):
        """The :class:`skilllib.envs.EnvSpec` the skills were trained on, from the manifest."""
        if self._env_spec is None:
            from skilllib.envs import EnvSpec

            self._env_spec = EnvSpec.from_manifest(self.manifest)
        return self._env_spec

    def make_env(self, **kwargs: Any):
        """The gymnasium env the skills were trained on, made from the manifest's env spec
        (its horizon unless ``max_episode_steps`` is given; ``kwargs`` go to
        ``gymnasium.make``). A spec whose module does not import, or whose model file changed,
        raises :class:`skilllib.EnvSpecError` naming it."""
        return self.env_spec.make(**kwargs)
