import subprocess
import sys

from skilllib import SkillLibrary

SCRIPT = r"""
import sys
for blocked in ("torch", "stable_baselines3"):
    sys.modules[blocked] = None  # any import of it now raises ImportError
import numpy as np
import skilllib
from skilllib import SkillLibrary
from skilllib.rollout import rollout_latents
from skilllib.quality import primitive_accuracy
skills = SkillLibrary(sys.argv[1]).load("pendulum/lts")
obs = np.zeros((5, skills.obs_dim), np.float32)
assert skills.act(obs, skills.latent(0, 1, 5)).shape == (5, 1)
assert skills.discriminate(obs).shape == (5, 4)
env = skills.make_env()
o, _ = env.reset(seed=0)
env.step(skills.act(o, skills.latent(2)))
acc = primitive_accuracy(skills.act, skills.discriminate, "pendulum", 4, episodes=1, horizon=60)
print(repr(acc["accuracy"]))
assert not any(m.startswith(("torch", "stable_baselines3")) and sys.modules[m] is not None
               for m in sys.modules)
print("ok")
"""


def test_runtime_runs_with_torch_unimportable(tmp_path, trained):
    _, exported = trained("pendulum")
    SkillLibrary(tmp_path).publish(exported, "pendulum/lts")
    result = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    accuracy, ok = result.stdout.split()
    assert ok == "ok"
    from skilllib.quality import primitive_accuracy

    skills = SkillLibrary(tmp_path).load("pendulum/lts")
    expected = primitive_accuracy(skills.act, skills.discriminate, "pendulum", 4, episodes=1,
                                  horizon=60)
    assert float(accuracy) == expected["accuracy"]
