"""Every library shipped in ``skilllib/pretrained`` carries the figures it was shipped with."""

import pytest

from skilllib import pretrained
from skilllib.envs import ENVS
from skilllib.train.recipes import algorithm_of

LIB = pretrained()
SKILLS = [(n, v) for n in LIB.names() if not n.endswith("-master") for v in LIB.versions(n)]
MASTERS = [(n, v) for n in LIB.names() if n.endswith("-master") for v in LIB.versions(n)
           if "downstream" not in LIB.manifest(n, v)]
DOWNSTREAM = [(n, v) for n in LIB.names() if n.endswith("-master") for v in LIB.versions(n)
              if "downstream" in LIB.manifest(n, v)]

SKILL_FIGURES = ("heldout_primitive_accuracy", "heldout_per_skill_accuracy", "heldout_episodes",
                 "judge_purity", "between_skill_variance", "within_skill_variance",
                 "transition_calibration_error", "transition_largest_jump",
                 "primitive_features", "static_primitives", "env_steps", "wall_seconds")
MASTER_FIGURES = ("success_pct", "wilson95_pct", "trials", "per_pair_success_pct",
                  "mean_final_target_posterior", "smooth_success_pct", "judge_purity",
                  "trial_seed", "train_seconds")


def test_every_env_ships_three_seeds_of_both_algorithms():
    shipped = {name.split("/")[0] for name, _ in SKILLS}
    assert set(ENVS) <= shipped  # every preset, and envs beyond them (hopper)
    for env in shipped:
        for algorithm in ("lts", "diayn"):
            seeds = sorted(LIB.manifest(f"{env}/{algorithm}", v)["training"]["seed"]
                           for v in LIB.versions(f"{env}/{algorithm}"))
            assert seeds == [0, 1, 2], (env, algorithm)


@pytest.mark.parametrize("name, version", SKILLS)
def test_skill_manifest_holds_every_shipping_figure(name, version):
    manifest = LIB.manifest(name, version)
    metrics = manifest["metrics"]
    missing = [key for key in SKILL_FIGURES if key not in metrics]
    assert not missing, f"{name}@{version} lacks {missing}"
    assert metrics["heldout_episodes"] >= 4
    # purity is a share of the judge's references: a whole number of them
    hits = metrics["judge_purity"] * metrics["judge_references"]
    assert hits == pytest.approx(round(hits), abs=1e-6) and 0 <= hits <= metrics["judge_references"]
    assert metrics["env_steps"] == manifest["training"]["config"]["total_steps"]
    assert manifest["recipe"]["name"] == name and "settings" in manifest["recipe"]


@pytest.mark.parametrize("name, version", SKILLS)
def test_every_shipped_skill_version_was_trained_by_its_recipe_as_it_stands(name, version):
    # a recipe changed without reshipping (or a version left from an older recipe) fails here
    from skilllib.train.config import SkillConfig
    from skilllib.train.recipes import config_from_recipe, recipe

    manifest = LIB.manifest(name, version)
    algorithm = name.split("/")[1]
    trained = SkillConfig.from_dict(manifest["training"]["config"])
    # the recipe's key is the env as the run named it: a preset key or a gymnasium id
    assert trained == config_from_recipe(trained.env, algorithm, seed=trained.seed,
                                         tensorboard=trained.tensorboard)
    assert trained.env_spec.key == name.split("/")[0]
    found = recipe(trained.env, algorithm)
    assert (manifest["recipe"]["why"], manifest["recipe"]["prior"]) == (found.why, found.prior)


@pytest.mark.parametrize("name, version", MASTERS)
def test_master_manifest_holds_its_evaluation(name, version):
    manifest = LIB.manifest(name, version)
    missing = [key for key in MASTER_FIGURES if key not in manifest["metrics"]]
    assert not missing, f"{name}@{version} lacks {missing}"
    trained_on = manifest["skills"]
    assert trained_on["name"] == name.removesuffix("-master")
    assert trained_on["version"] in LIB.versions(trained_on["name"])
    # a variant's library (cartpole/lts-spread) is driven in its algorithm's mode
    algorithm = algorithm_of(trained_on["name"].split("/")[1])
    assert manifest["mode"] == ("path" if algorithm == "lts" else "weights")


def test_every_shipped_skill_version_has_its_master():
    trained_on = {(LIB.manifest(n, v)["skills"]["name"], LIB.manifest(n, v)["skills"]["version"])
                  for n, v in MASTERS}
    assert set(SKILLS) <= trained_on, sorted(set(SKILLS) - trained_on)


def test_loading_mujoco_skills_under_another_mujoco_warns(monkeypatch):
    import warnings

    import skilllib.store.manifests

    lib = pretrained()
    trained = lib.manifest("halfcheetah/lts", "latest")["package_versions"]["mujoco"]
    monkeypatch.setattr(skilllib.store.manifests, "package_version", lambda name: "0.0.1")
    with pytest.warns(RuntimeWarning, match=f"trained with mujoco {trained}.*0.0.1"):
        lib.load("halfcheetah/lts")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lib.load("pendulum/lts")  # a classic-control env: no simulator version to match
    monkeypatch.setattr(skilllib.store.manifests, "package_version", lambda name: trained)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lib.load("halfcheetah/lts")


def test_the_figures_the_readme_and_results_page_state_are_the_shipped_ones():
    """README's Table 1 and docs/results.md are generated from the manifests and bench/results;
    an edit by hand or a reship without regenerating them fails here."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, "bench/results_page.py", "--check"], cwd=root,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("name, version", DOWNSTREAM)
def test_downstream_master_manifest_holds_its_curve(name, version):
    manifest = LIB.manifest(name, version)
    curve = manifest["training"]["curve"]
    assert curve[-1]["steps"] == manifest["downstream"]["budget_steps"]
    assert manifest["metrics"]["heldout_success"] == curve[-1]["success"]
    assert manifest["training"]["steps"] <= manifest["downstream"]["budget_steps"]
