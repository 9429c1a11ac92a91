"""Any gymnasium env: a user's env in a module of its own, trained, exported and used by name
alone in fresh processes; bad env input refused before anything is written; libraries that
carry their env spec; the installed package's library never written by default."""

import hashlib
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from skilllib import EnvSpecError, SkillLibrary, SkillLibraryError
from skilllib.cli import main
from skilllib.envs import ENVS, EnvSpec, env_spec

MODULE = textwrap.dedent('''
    import gymnasium as gym
    import numpy as np


    class Drift(gym.Env):
        """A point on a line: the action moves it, the observation is (x, v)."""

        def __init__(self, gain=0.1):
            self.gain = gain
            self.observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
            self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
            self.state = np.zeros(2)

        def _get_obs(self):
            return self.state.astype(np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self.state = self.np_random.uniform(-0.05, 0.05, 2)
            return self._get_obs(), {}

        def step(self, action):
            v = float(np.clip(action, -1, 1)[0]) * self.gain
            self.state = np.clip([self.state[0] + v, v / self.gain], -1.0, 1.0)
            return self._get_obs(), 0.0, False, False, {}


    class DictActions(Drift):
        def __init__(self):
            super().__init__()
            self.action_space = gym.spaces.Dict({"a": gym.spaces.Discrete(2)})


    gym.register(id="Drift-v0", entry_point=f"{__name__}:Drift")
    gym.register(id="DictActions-v0", entry_point=f"{__name__}:DictActions")
''')
TINY = ["--steps", "300", "--learning-starts", "100", "--batch-size", "32", "--n-envs", "2",
        "--buffer-size", "1000", "--no-tensorboard", "--no-progress",
        "--horizon", "50"]


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    """A module of the user's, ``user_drift``, importable here and in spawned workers."""
    (tmp_path / "user_drift.py").write_text(MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    return "user_drift:Drift-v0"


def test_a_gymnasium_id_resolves_to_a_spec_with_stated_defaults(user_module):
    spec = env_spec(user_module)
    assert (spec.key, spec.gym_id, spec.horizon, spec.kwargs) == (
        "drift", "user_drift:Drift-v0", 250, {})
    assert spec.feature_dims == (0, 1) and spec.feature_names == ("obs[0]", "obs[1]")
    # the discriminator's dims are the judge's default when given
    assert env_spec(user_module, disc_dims=(1,)).feature_dims == (1,)
    # make kwargs travel in the spec and reach the env
    made = env_spec(user_module, kwargs={"gain": 0.5}).make()
    assert made.unwrapped.gain == 0.5 and made.spec.max_episode_steps == 250
    # a preset is a named spec, nothing more
    assert env_spec("pendulum") is ENVS["pendulum"]
    assert EnvSpec.from_json(spec.to_json()) == spec
    # a spec given whole keeps its own features (the whole-observation default is an id's)
    own = EnvSpec("mine", "user_drift:Drift-v0", (1,))
    assert env_spec(own).feature_dims == (1,)


@pytest.mark.parametrize("env, extra, message", [
    ("NoSuchEnv-v3", [], "unknown env 'NoSuchEnv-v3'"),
    ("missing_module_xyz:Drift-v0", [], "module 'missing_module_xyz'"),
    ("user_drift:Drift-v0", ["--features", "0,7"], r"feature dims \[0, 7\]"),
    ("user_drift:Drift-v0", ["--disc-dims", "2"], r"discriminator dims \[2\]"),
    ("user_drift:DictActions-v0", [], "Box or a Discrete action space, got Dict"),
])
def test_bad_env_input_is_one_line_exit_2_and_writes_nothing(user_module, tmp_path, capsys,
                                                             env, extra, message):
    import re

    out = tmp_path / "run"
    assert main(["train", "--env", env, "--out", str(out), *TINY, *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(message, err), err
    assert not out.exists()


@pytest.mark.slow
def test_a_user_env_trains_on_worker_processes_and_loads_by_name_in_a_fresh_one(
        user_module, tmp_path, capsys):
    runs = tmp_path / "runs"
    # two seeds on two spawned workers: each makes the env from the config's spec
    assert main(["train", "--env", user_module, "--algo", "diayn", "--seeds", "0,1", "--jobs",
                 "2", "--out", str(runs), "--features", "0", *TINY]) == 0
    err = capsys.readouterr().err
    assert "No recipe for user_drift:Drift-v0" in err  # the default recipe, printed
    recipe = json.loads((runs / "seed0" / "recipe.json").read_text())
    assert recipe["settings"]["hidden"] == 32 and recipe["overrides"]["features"] == [0]
    lib_root = tmp_path / "lib"
    assert main(["export", str(runs / "seed1"), "--library", str(lib_root), "--name",
                 "drift/diayn"]) == 0
    manifest = SkillLibrary(lib_root).manifest("drift/diayn")
    spec = manifest["env"]["spec"]
    assert (spec["gym_id"], spec["horizon"], spec["feature_dims"]) == (
        "user_drift:Drift-v0", 50, [0])
    assert manifest["env"]["versions"]["mujoco"] is None  # no simulator to match
    assert manifest["recipe"]["why"].startswith("No recipe")
    assert manifest["training"]["seed"] == 1
    # a fresh process that never imported the module: the manifest alone makes the env
    probe = textwrap.dedent(f'''
        import sys
        from skilllib import SkillLibrary
        skills = SkillLibrary({str(lib_root)!r}).load("drift/diayn")
        assert "user_drift" not in sys.modules
        env = skills.make_env()
        obs, _ = env.reset(seed=0)
        print(type(env.unwrapped).__name__, env.spec.max_episode_steps, obs.shape)
    ''')
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(tmp_path)}, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["Drift", "50", "(2,)"]
    # a judged master over it, by the library's name alone (meta ship's spawned worker)
    capsys.readouterr()
    assert main(["meta", "ship", "--env", "drift", "--algo", "diayn", "--library",
                 str(lib_root), "--decisions", "32", "--trials", "1", "--jobs", "2",
                 "--recipe", "plain"]) == 0
    row = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    master = SkillLibrary(lib_root).manifest("drift/diayn-master")
    assert master["skills"]["name"] == "drift/diayn" and row["name"] == "drift/diayn-master"


def test_a_library_whose_module_does_not_import_names_it(user_module, tmp_path):
    runs = tmp_path / "run"
    assert main(["train", "--env", user_module, "--algo", "lts", "--out", str(runs),
                 *TINY]) == 0
    lib = SkillLibrary(tmp_path / "lib")
    assert main(["export", str(runs), "--library", str(lib.root), "--name", "drift/lts"]) == 0
    path = lib.root / "drift" / "lts" / "1" / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest["env"]["spec"]["gym_id"] = "gone_module_xyz:Drift-v0"  # the user's module moved
    path.write_text(json.dumps(manifest))
    skills = lib.load("drift/lts")  # the ONNX models load: the env is made on demand
    with pytest.raises(SkillLibraryError, match="module 'gone_module_xyz'") as raised:
        skills.make_env()
    assert isinstance(raised.value, EnvSpecError)


def test_a_changed_model_file_is_refused(tmp_path):
    model = tmp_path / "model.xml"
    model.write_text("<mujoco/>")
    spec = EnvSpec("mine", "HalfCheetah-v5", (8,), model_file=str(model),
                   model_sha256=hashlib.sha256(b"<mujoco/>").hexdigest())
    assert spec.model_path() == model
    model.write_text("<mujoco><option/></mujoco>")
    with pytest.raises(EnvSpecError, match="not the model the skills were trained on"):
        spec.make()


def test_old_manifests_migrate_with_their_figures(tmp_path):
    """Schema 1 (no env spec) reads as its preset with what the manifest records, in memory
    and through ``library migrate``; no file or figure changes."""
    import shutil

    from skilllib import pretrained
    from skilllib.store.manifests import migrate

    shipped = pretrained().manifest("cartpole/lts")
    old = {k: v for k, v in shipped.items() if k != "migrated_from_schema"}
    old["schema_version"] = 1
    old["env"] = {k: v for k, v in shipped["env"].items() if k not in ("spec", "versions")}
    new = migrate(old)
    assert new["env"]["spec"] == shipped["env"]["spec"]
    assert new["env"]["spec"]["horizon"] == 1000  # the recipe's, as the manifest records
    assert new["metrics"] == old["metrics"] and new["files"] == old["files"]
    root = tmp_path / "lib"
    shutil.copytree(pretrained().root / "cartpole" / "lts", root / "cartpole" / "lts")
    path = root / "cartpole" / "lts" / str(shipped["version"]) / "manifest.json"
    path.write_text(json.dumps(old))
    lib = SkillLibrary(root)
    assert lib.manifest("cartpole/lts", shipped["version"])["env"]["spec"]["horizon"] == 1000
    assert f"cartpole/lts@{shipped['version']}" in lib.migrate()
    assert json.loads(path.read_text())["schema_version"] == 2
    assert lib.migrate() == []  # once only
    assert lib.verify("cartpole/lts", shipped["version"])["ok"]


def _tree_hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_writing_commands_never_write_the_installed_package(tmp_path, monkeypatch, capsys):
    from skilllib import PRETRAINED_ROOT

    before = _tree_hashes(PRETRAINED_ROOT)
    monkeypatch.delenv("SKILLLIB_LIBRARY", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    user = tmp_path / "data" / "skilllib" / "library"
    tiny = ["--set", "total_steps=300", "--set", "learning_starts=100", "--set",
            "batch_size=32", "--set", "n_envs=4", "--set", "buffer_size=1000"]
    assert main(["ship", "--env", "pendulum", "--algo", "diayn", "--seeds", "0", "--jobs", "1",
                 "--quiet", *tiny]) == 0
    assert SkillLibrary(user).versions("pendulum/diayn") == [1]
    assert main(["meta", "ship", "--env", "pendulum", "--algo", "diayn", "--decisions", "32",
                 "--trials", "1", "--jobs", "1", "--recipe", "plain"]) == 0
    assert SkillLibrary(user).versions("pendulum/diayn-master") == [1]
    assert main(["library", "copy", "pendulum/lts", "--from", str(PRETRAINED_ROOT)]) == 0
    assert SkillLibrary(user).versions("pendulum/lts") == [1]
    capsys.readouterr()
    assert main(["downstream", "--tasks", "PendulumModeSchedule", "--methods", "lts-select",
                 "--seeds", "0", "--publish", "--out", str(tmp_path / "ds")]) == 2
    assert "--library" in capsys.readouterr().err and not (tmp_path / "ds").exists()
    monkeypatch.setenv("SKILLLIB_LIBRARY", str(tmp_path / "mine"))
    assert main(["library", "copy", "pendulum/lts", "--from", str(PRETRAINED_ROOT)]) == 0
    assert SkillLibrary(tmp_path / "mine").versions("pendulum/lts") == [1]
    assert _tree_hashes(PRETRAINED_ROOT) == before
    with pytest.raises(SystemExit):
        main(["ship", "--help"])
    assert "XDG_DATA_HOME" in capsys.readouterr().out
