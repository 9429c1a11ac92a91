"""What ``SkillSet``'s input checks cost: ``act`` and ``discriminate`` against the bare
onnxruntime call on the same feed, at batch 1 and 64, on shipped skill sets (the median call, the
calls interleaved).

    python bench/runtime_overhead.py [--skills pendulum/lts,halfcheetah/lts] [--calls 20000]

Two paths of ``act``: a latent the skill set made (``skills.latent``, checked once and its
rows reused), as a rollout passes it, and the caller's own latent (a writable array), as a
master hands one each step: (B, N) float32, (N,) float32 and (B, N) float64 of the same values
each call (a small latent whose bytes passed once is not checked again), and ``new_z``, a latent
of new values every call (checked every call). Prints one JSON line with the microseconds per call and the ratios. Targets: ``act``
<= 1.3x the bare call at batch 1 for every path, <= 1.1x at batch 64 for a made latent.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time

import numpy as np

from skilllib import pretrained
from skilllib.cli.usage import report_errors


def _us(fns: list, calls: int) -> list[float]:
    """The median microseconds of one call of each function, the functions called in turn
    within every round, so that a change of machine load touches all alike."""
    for fn in fns:
        for _ in range(calls // 10):
            fn()
    clock = time.perf_counter_ns
    times = np.empty((len(fns), calls))
    for call in range(calls):
        for index, fn in enumerate(fns):
            start = clock()
            fn()
            times[index, call] = clock() - start
    return [float(t) / 1e3 for t in np.median(times, axis=1)]


def measure(reference: str, batch: int, calls: int) -> dict:
    skills = pretrained().load(reference)
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((batch, skills.obs_dim)).astype(np.float32)
    z = skills.latent(0, 1, k=3)
    z_rows = np.ascontiguousarray(np.broadcast_to(np.asarray(z, np.float32),
                                                  (batch, skills.num_skills)))
    policy, disc = skills._policy, skills._discriminator  # the bare sessions
    feed = {"obs": obs, "z": z_rows}
    own, own_1d, own_f64 = z_rows.copy(), np.array(z, np.float32), z_rows.astype(np.float64)
    # a latent of new values every call (a latent-mode master's continuous choice): a draw
    # from 4096 points of the simplex, more than the checked-latent cache keeps
    points = rng.dirichlet(np.ones(skills.num_skills), size=(4096, batch)).astype(np.float32)
    fresh = itertools.cycle([np.array(p) for p in points])
    bare_act, act, act_own, act_1d, act_f64, act_new, bare_disc, discriminate = _us(
        [lambda: policy.run(["action"], feed), lambda: skills.act(obs, z),
         lambda: skills.act(obs, own), lambda: skills.act(obs, own_1d),
         lambda: skills.act(obs, own_f64), lambda: skills.act(obs, next(fresh)),
         lambda: disc.run(None, {"obs": obs}), lambda: skills.discriminate(obs)], calls)
    return {"skills": skills.label, "batch": batch,
            "bare_act_us": round(bare_act, 2), "act_us": round(act, 2),
            "act_ratio": round(act / bare_act, 3),
            "act_own_z_us": round(act_own, 2), "act_own_z_ratio": round(act_own / bare_act, 3),
            "act_own_1d_z_ratio": round(act_1d / bare_act, 3),
            "act_own_f64_z_ratio": round(act_f64 / bare_act, 3),
            "act_new_z_ratio": round(act_new / bare_act, 3),
            "bare_discriminate_us": round(bare_disc, 2),
            "discriminate_us": round(discriminate, 2),
            "discriminate_ratio": round(discriminate / bare_disc, 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skills", default="pendulum/lts,halfcheetah/lts")
    parser.add_argument("--calls", type=int, default=20_000)
    args = parser.parse_args()
    rows = [measure(ref.strip(), batch, args.calls if batch == 1 else args.calls // 4)
            for ref in args.skills.split(",") for batch in (1, 64)]
    print(json.dumps({"bench": "runtime_overhead", "rows": rows}))


if __name__ == "__main__":
    sys.exit(report_errors(main))
