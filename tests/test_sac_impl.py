"""The two SAC implementations: the fast path checked independently, the reference trainable,
and ``sac_impl="auto"`` falling back when the fast kernels are missing."""

import warnings

import pytest
import torch
from stable_baselines3.common.logger import configure
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch import nn

import skilllib.train.impl as fast_path
from skilllib.errors import InvalidInputError
from skilllib.train.config import SkillConfig
from skilllib.train.discrete_sac import DiscreteSAC
from skilllib.train.fast.discrete_sac import FastDiscreteSAC
from skilllib.train.fast.sac import FastSAC
from skilllib.train.sac import ReferenceSAC
from skilllib.train.trainer import SkillTrainer, make_skill_vec_env

B = 64


class _Fixed:
    def __init__(self, batch):
        self.batch = batch

    def sample(self, *args, **kwargs):
        return self.batch


def _critic_nets(stacked) -> list[nn.Sequential]:
    """Separate Q-networks (Linear-ReLU) with a stacked critic's weights."""
    nets = []
    for c in range(stacked.n_critics):
        layers = []
        for index, (w, b) in enumerate(zip(stacked.weights, stacked.biases)):
            linear = nn.Linear(w.shape[1], w.shape[2])
            with torch.no_grad():
                linear.weight.copy_(w[c].T)
                linear.bias.copy_(b[c, 0])
            layers.append(linear)
            if index < len(stacked.weights) - 1:
                layers.append(nn.ReLU())
        nets.append(nn.Sequential(*layers))
    return nets


def test_fast_discrete_sac_step_equals_one_written_here_with_autograd():
    """Christodoulou's discrete SAC, one gradient step of each loss, from its equations."""
    config = SkillConfig(env="cartpole", n_envs=1, tensorboard=False)
    model = FastDiscreteSAC("MlpPolicy", make_skill_vec_env(config), batch_size=B,
                            learning_starts=0, policy_kwargs={"net_arch": [32] * 3},
                            device="cpu", seed=0)
    actor = nn.Sequential(*[nn.Linear(m.in_features, m.out_features) if isinstance(m, nn.Linear)
                            else nn.ReLU() for m in model.actor.logits_net])
    actor.load_state_dict(model.actor.logits_net.state_dict())
    critics, targets = _critic_nets(model.critic), _critic_nets(model.critic_target)
    log_alpha = model.log_ent_coef.detach().clone().requires_grad_(True)
    lr, gamma, tau, target_entropy = 3e-4, model.gamma, model.tau, model.target_entropy

    g = torch.Generator().manual_seed(5)
    obs_dim = model.observation_space.shape[0]
    obs, next_obs = torch.randn(B, obs_dim, generator=g), torch.randn(B, obs_dim, generator=g)
    actions = torch.randint(0, 2, (B, 1), generator=g)
    dones = (torch.rand(B, 1, generator=g) < 0.1).float()
    rewards = torch.randn(B, 1, generator=g)
    model.replay_buffer = _Fixed(ReplayBufferSamples(obs, actions.float(), next_obs, dones,
                                                     rewards, None))
    model.set_logger(configure(None, []))
    model.train(1, B)

    # the entropy coefficient: raise α when H(π(·|s)) falls below the target
    log_p = torch.log_softmax(actor(obs), dim=1)
    entropy = -(log_p.exp() * log_p).sum(dim=1)
    alpha = log_alpha.detach().exp()
    alpha_opt = torch.optim.Adam([log_alpha], lr=lr)
    (log_alpha * (entropy - target_entropy).detach()).mean().backward()
    alpha_opt.step()
    # the critics: soft Bellman target with the exact expectation over actions
    with torch.no_grad():
        next_log_p = torch.log_softmax(actor(next_obs), dim=1)
        next_q = torch.min(torch.stack([t(next_obs) for t in targets]), dim=0).values
        next_v = (next_log_p.exp() * (next_q - alpha * next_log_p)).sum(dim=1, keepdim=True)
        y = rewards + (1 - dones) * gamma * next_v
    critic_params = [p for net in critics for p in net.parameters()]
    critic_opt = torch.optim.Adam(critic_params, lr=lr)
    loss = 0.5 * sum(((q(obs).gather(1, actions) - y) ** 2).mean() for q in critics)
    loss.backward()
    critic_opt.step()
    # the actor, against the critics as updated
    with torch.no_grad():
        min_q = torch.min(torch.stack([q(obs) for q in critics]), dim=0).values
    actor_opt = torch.optim.Adam(actor.parameters(), lr=lr)
    log_p = torch.log_softmax(actor(obs), dim=1)
    (log_p.exp() * (alpha * log_p - min_q)).sum(dim=1).mean().backward()
    actor_opt.step()
    with torch.no_grad():
        for t, q in zip(targets, critics):
            for pt, pq in zip(t.parameters(), q.parameters()):
                pt.lerp_(pq, tau)

    def diff(a, b):
        return max(float((x - y).detach().abs().max()) for x, y in zip(a, b))

    assert diff(actor.parameters(), model.actor.logits_net.parameters()) < 1e-5
    for mine, theirs in ((critics, model.critic), (targets, model.critic_target)):
        rebuilt = _critic_nets(theirs)
        for a, b in zip(mine, rebuilt):
            assert diff(a.parameters(), b.parameters()) < 1e-5
    assert abs(float(log_alpha) - float(model.log_ent_coef)) < 1e-6


@pytest.mark.parametrize("env, fast_cls, reference_cls, same", [
    ("pendulum", FastSAC, ReferenceSAC, True), ("cartpole", FastDiscreteSAC, DiscreteSAC, False)])
def test_both_implementations_train_the_same_library(tiny, env, fast_cls, reference_cls, same):
    """The same seed trains the same networks on either path: the fast path's gradients are
    autograd's up to float rounding, so what training moved (the actor's and the
    discriminator's parameters, from the same initial values) points the same way on both, each
    on its own class. Over a Discrete action space a rounding flips a sampled action now and
    then and the runs part ways (their single steps are compared in test_sac.py): there, each
    trains from the same start."""
    moves = {}
    for impl in ("fast", "reference"):
        trainer = SkillTrainer(tiny(env=env, sac_impl=impl, deterministic_envs=1))
        assert type(trainer.model) is (fast_cls if impl == "fast" else reference_cls)
        assert trainer.objective.fast is (impl == "fast")
        nets = (trainer.model.actor, trainer.discriminator)
        before = [torch.cat([p.detach().flatten() for p in net.parameters()]) for net in nets]
        trainer.train()
        # (300 - 100) / 2 envs gradient steps, each updating the discriminator once
        assert trainer.objective.totals.counts["train/discriminator_loss"] == 100
        after = [torch.cat([p.detach().flatten() for p in net.parameters()]) for net in nets]
        moves[impl] = ([b - a for a, b in zip(before, after)], before)
    (fast, start_f), (reference, start_r) = moves["fast"], moves["reference"]
    for a, b, x, y in zip(fast, reference, start_f, start_r):
        assert torch.equal(x, y)  # the same initial networks
        assert a.abs().max() > 1e-4  # training moved them
        cosine = float(torch.nn.functional.cosine_similarity(a, b, dim=0))
        assert cosine > 0.95 or not same, cosine


def test_the_reference_path_imports_nothing_of_fast(tmp_path):
    import subprocess
    import sys

    code = ("import sys\n"
            "from skilllib.train import SkillConfig, SkillTrainer\n"
            "SkillTrainer(SkillConfig(env='pendulum', total_steps=200, learning_starts=100, "
            "batch_size=32, n_envs=2, buffer_size=500, tensorboard=False, "
            "sac_impl='reference')).train()\n"
            "print(sorted(m for m in sys.modules if m.startswith('skilllib.train.fast')))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip() == "[]"


def test_reference_resumes_exactly(tiny, tmp_path):
    config = tiny(sac_impl="reference", total_steps=200)
    whole = SkillTrainer(config)
    whole.train()
    part = SkillTrainer(tiny(sac_impl="reference", total_steps=150), run_dir=tmp_path / "r")
    part.train()
    resumed = SkillTrainer.resume(tmp_path / "r", total_steps=200)
    resumed.train()
    for a, b in zip(whole.model.policy.parameters(), resumed.model.policy.parameters()):
        assert torch.equal(a, b)


def test_a_run_resumes_under_the_implementation_that_wrote_its_checkpoint(tiny, tmp_path,
                                                                          monkeypatch):
    SkillTrainer(tiny(sac_impl="fast", total_steps=150), run_dir=tmp_path / "r").train()
    config = (tmp_path / "r" / "config.json")
    config.write_text(config.read_text().replace('"sac_impl": "fast"', '"sac_impl": "auto"'))
    resumed = SkillTrainer.resume(tmp_path / "r", total_steps=200)
    assert resumed.sac_impl == "fast" and resumed.num_timesteps == 150
    with pytest.raises(InvalidInputError, match="resume with --sac-impl fast"):
        SkillTrainer.resume(tmp_path / "r", sac_impl="reference")
    # where auto would pick the reference (no kernels), the fast checkpoint says why it cannot
    monkeypatch.setattr(fast_path, "kernels_ok", lambda: (False, "no threshold_backward"))
    with pytest.raises(InvalidInputError, match=r"cannot run \(no threshold_backward\).*fast path"):
        SkillTrainer.resume(tmp_path / "r")


def test_the_cli_resumes_with_sac_impl_and_refuses_the_other(tiny, tmp_path, capsys):
    from skilllib.cli import main

    SkillTrainer(tiny(sac_impl="reference", total_steps=150), run_dir=tmp_path / "r").train()
    assert main(["train", "--resume", str(tmp_path / "r"), "--sac-impl", "fast",
                 "--steps", "200", "--no-progress"]) == 2
    assert "--sac-impl reference" in capsys.readouterr().err
    assert main(["train", "--resume", str(tmp_path / "r"), "--sac-impl", "reference",
                 "--steps", "200", "--no-progress"]) == 0
    assert SkillTrainer.resume(tmp_path / "r").num_timesteps == 200


def test_auto_falls_back_to_the_reference_with_one_warning(tiny, monkeypatch):
    monkeypatch.setattr(fast_path, "kernels_ok", lambda: (False, "no torch._fused_adam_"))
    fast_path._warn_fallback.cache_clear()
    with pytest.warns(RuntimeWarning, match="no torch._fused_adam_"):
        trainer = SkillTrainer(tiny(sac_impl="auto"))
    assert trainer.sac_impl == "reference" and type(trainer.model) is ReferenceSAC
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once: the second trainer warns no more
        SkillTrainer(tiny(sac_impl="auto"))
    with pytest.raises(RuntimeError, match="sac_impl 'fast' needs torch kernels"):
        SkillTrainer(tiny(sac_impl="fast"))
    fast_path._warn_fallback.cache_clear()


WITHOUT_KERNELS = """
import warnings
import torch


class _Missing:  # an op this torch does not have: looking up its overload fails
    def __getattr__(self, name):
        raise AttributeError(f"no such op overload {name}")


for op in ("threshold_backward", "hardtanh_backward"):
    setattr(torch.ops.aten, op, _Missing())
del torch._fused_adam_

from export import export_trainer  # every training module imports without the kernels
from skilllib import SkillLibrary
from skilllib.train import SkillConfig, SkillTrainer

with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    trainer = SkillTrainer(SkillConfig(env="pendulum", total_steps=200, learning_starts=100,
                                       batch_size=32, n_envs=2, buffer_size=500,
                                       tensorboard=False))
    trainer.train()
fallbacks = [w for w in caught if "fast SAC kernels are unavailable" in str(w.message)]
export_trainer(trainer, OUT + "/export")
lib = SkillLibrary(OUT + "/lib")
skills = lib.load("pendulum/lts", lib.publish(OUT + "/export", "pendulum/lts"))
print(trainer.sac_impl, len(fallbacks), skills.act(skills.make_env().reset(seed=0)[0],
                                                   skills.latent(0)).shape)
"""


def test_a_torch_without_the_fast_kernels_trains_exports_and_loads_on_the_reference(tmp_path):
    """The fallback that holds: with the private kernels gone, every module imports, ``auto``
    trains on the reference path with one warning, and the export loads."""
    import subprocess
    import sys

    code = f"OUT = {str(tmp_path)!r}\n" + WITHOUT_KERNELS
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split() == ["reference", "1", "(1,)"]


def test_an_unknown_implementation_is_refused(tiny):
    with pytest.raises(ValueError, match="unknown sac_impl 'jax'"):
        tiny(sac_impl="jax")
