"""Per-env recipes, their command-line overrides and the shipping command on a tiny budget."""

import json

import pytest

from skilllib import SkillLibrary
from skilllib.cli import main
from skilllib.train.config import SkillConfig
from skilllib.train.recipes import RECIPES, config_from_recipe, recipe

TINY = ["--steps", "200", "--learning-starts", "100", "--batch-size", "32", "--n-envs", "4",
        "--buffer-size", "1000", "--no-tensorboard", "--no-progress"]
TINY_SET = ["--set", "total_steps=300", "--set", "learning_starts=100", "--set", "batch_size=32",
            "--set", "n_envs=4", "--set", "buffer_size=2000"]


def test_every_env_and_algorithm_has_a_recipe_that_builds_a_config():
    from skilllib.envs import ENVS

    for env in RECIPES:
        for algorithm in ("lts", "diayn"):
            config = config_from_recipe(env, algorithm)
            assert (config.env, config.algorithm) == (env, algorithm)
            found = recipe(env, algorithm)
            for key, value in {**found.settings, **found.extra}.items():
                got = getattr(config, key)
                assert (list(got) if isinstance(got, tuple) else got) == (
                    list(value) if isinstance(value, tuple) else value), (env, algorithm, key)
    # every preset has one; beyond them, recipes of gymnasium ids (Hopper-v5) that no preset
    # covers: their env comes from the id alone
    assert set(ENVS) <= set(RECIPES)
    assert all(config_from_recipe(e, "lts").env_spec.key not in ENVS
               for e in set(RECIPES) - set(ENVS))
    with pytest.raises(ValueError, match="no recipe for env 'acrobot'"):
        recipe("acrobot", "lts")


def test_an_env_without_a_recipe_gets_the_default_from_its_spaces():
    from skilllib.train.recipes import find_recipe

    found, default = find_recipe("Acrobot-v1", "diayn")  # Discrete(3) actions, 6 obs dims
    assert default and found.why.startswith("No recipe for Acrobot-v1")
    assert "discrete SAC" in found.why and found.settings["hidden"] == 32  # 6 + 1 <= 8 dims
    config = config_from_recipe("Acrobot-v1", "diayn", seed=3)
    assert (config.net_hidden, config.n_envs, config.gradient_steps) == (32, 8, 2)
    assert config.env_spec.key == "acrobot" and config.env_spec.feature_dims == tuple(range(6))
    small, _ = find_recipe("MountainCarContinuous-v0", "lts")  # the id, not the preset key
    assert small.settings["hidden"] == 32  # 2 + 1 dims: classic control's width


def test_train_starts_from_the_recipe_and_options_override_it(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["train", "--env", "pendulum", "--algo", "lts", "--out", str(out), *TINY,
                 "--set", "ent_coef=0.2", "--set", "disc_dims=[1,2]"]) == 0
    config = json.loads((out / "config.json").read_text())
    expected = config_from_recipe("pendulum", "lts")
    assert config["gradient_steps"] == expected.gradient_steps  # from the recipe
    assert config["n_envs"] == 4 and config["total_steps"] == 200  # the options given
    # --set; a number for ent_coef is written as a recipe writes it, so the run's config
    # equals the recipe's that names it
    assert config["ent_coef"] == "0.2" and config["disc_dims"] == [1, 2]
    assert SkillConfig(ent_coef=0.2) == SkillConfig(ent_coef=" 0.2")
    plain = tmp_path / "plain"
    assert main(["train", "--env", "pendulum", "--recipe", "none", "--out", str(plain),
                 *TINY]) == 0
    assert json.loads((plain / "config.json").read_text())["gradient_steps"] == (
        SkillConfig.gradient_steps)
    capsys.readouterr()
    assert main(["train", "--out", str(tmp_path / "bad"), "--set", "colour=red", *TINY]) == 2
    assert "colour" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_an_option_that_conflicts_with_the_recipe_names_the_recipes_field(tmp_path, capsys):
    out = tmp_path / "r"
    # pendulum/lts collects two of its envs deterministically: two envs leave none sampling
    assert main(["train", "--env", "pendulum", "--algo", "lts", "--out", str(out),
                 "--n-envs", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "got 2 with n_envs 2" in err
    assert "deterministic_envs=2 from recipe pendulum/lts" in err and "disc_still=" not in err
    assert not out.exists()
    assert main(["train", "--env", "pendulum", "--algo", "lts", "--out", str(out), *TINY,
                 "--n-envs", "2", "--set", "deterministic_envs=1"]) == 0


def test_set_takes_a_tuple_field_as_comma_separated_numbers(tmp_path, capsys):
    from skilllib.cli.train import _parse_sets

    assert _parse_sets(["train_mixes=0.1,0.5,0.9", "disc_dims=0,2"]) == {
        "train_mixes": (0.1, 0.5, 0.9), "disc_dims": (0, 2)}
    assert _parse_sets(["train_mixes=[0.2,0.8]"]) == {"train_mixes": (0.2, 0.8)}
    capsys.readouterr()
    assert main(["train", "--out", str(tmp_path / "bad"), "--set", "disc_dims=0.5,1",
                 *TINY]) == 2
    err = capsys.readouterr().err
    assert "disc_dims takes comma-separated integers" in err and "'0.5,1'" in err
    assert not (tmp_path / "bad").exists()


def test_help_says_where_recipes_live(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    assert "skilllib/train/recipes.py" in capsys.readouterr().out


@pytest.mark.slow
def test_ship_trains_measures_and_publishes_one_version_per_seed(tmp_path, capsys):
    root = tmp_path / "lib"
    assert main(["ship", "--env", "pendulum", "--algo", "lts", "--seeds", "0,1", "--jobs", "2",
                 "--library", str(root), *TINY_SET]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.strip().splitlines()]
    assert [(r["name"], r["version"], r["seed"]) for r in rows] == [
        ("pendulum/lts", 1, 0), ("pendulum/lts", 2, 1)]
    lib = SkillLibrary(root)
    for version, seed in ((1, 0), (2, 1)):
        assert lib.verify("pendulum/lts", version)["ok"]
        manifest = lib.manifest("pendulum/lts", version)
        assert manifest["training"]["seed"] == seed and manifest["training"]["steps"] == 300
        metrics = manifest["metrics"]
        for key in SHIPPED_FIGURES:
            assert key in metrics, key
        assert metrics["env_steps"] == 300 and metrics["heldout_episodes"] == 4
        # Pendulum never ends early: 20 reference episodes x 10 windows of 50 steps x 4 skills
        assert metrics["judge_references"] == 800 and len(metrics["primitive_features"]) == 4
        assert metrics["static_rule"] == "within-episode"
        # each pair's own figures, whose means over the six pairs are the library's
        pairs = metrics["transition_pairs"]
        assert sorted(pairs) == ["0-1", "0-2", "0-3", "1-2", "1-3", "2-3"]
        assert all(len(p["shares"]) == 11 for p in pairs.values())
        assert all(len(p["other_mass"]) == 11 and isinstance(p["crossing"], bool)
                   for p in pairs.values())
        for key in ("calibration_error", "largest_jump"):
            mean = sum(p[key] for p in pairs.values()) / len(pairs)
            assert abs(mean - metrics[f"transition_{key}"]) < 1e-12
        for primitive in metrics["primitive_features"]:
            assert len(primitive["episode_std"]) == len(primitive["std"])
            # the pooled std of a feature is never below its mean within-episode std
            assert all(p >= e - 1e-4 for p, e in zip(primitive["std"], primitive["episode_std"]))
        assert manifest["recipe"]["name"] == "pendulum/lts"
        assert manifest["recipe"]["overrides"]["total_steps"] == 300
    # the figures are those of the published ONNX skills, measured again the same way
    from evaluation.library_quality import library_figures

    again = library_figures(lib.load("pendulum/lts", 1))
    published = lib.manifest("pendulum/lts", 1)["metrics"]
    assert {k: published[k] for k in again} == again
    assert main(["ship", "--env", "pendulum", "--algo", "lts", "--seeds", "0",
                 "--library", str(root), "--set", "seed=3"]) == 2


SHIPPED_FIGURES = ("heldout_primitive_accuracy", "judge_purity", "between_skill_variance",
                   "within_skill_variance", "transition_calibration_error",
                   "transition_largest_jump", "transition_pairs", "primitive_features",
                   "static_primitives", "env_steps", "wall_seconds")


def test_a_recipe_variant_trains_its_algorithm_with_its_own_settings(tmp_path, capsys):
    from skilllib.train.recipes import algorithm_of, variants

    assert variants("cartpole") == ["lts-spread"] and algorithm_of("lts-spread") == "lts"
    base, spread = config_from_recipe("cartpole", "lts"), config_from_recipe("cartpole",
                                                                            "lts-spread")
    assert spread.algorithm == "lts" and spread.disc_noise == 0.05 and base.disc_noise == 0.0
    differ = {k for k, v in spread.to_dict().items() if base.to_dict()[k] != v}
    assert differ == {"disc_noise"}  # the variant changes what it says, nothing else
    out = tmp_path / "spread"
    assert main(["train", "--env", "cartpole", "--algo", "lts", "--variant", "spread",
                 "--out", str(out), *TINY]) == 0
    assert json.loads((out / "config.json").read_text())["disc_noise"] == 0.05
    record = json.loads((out / "recipe.json").read_text())
    assert record["name"] == "cartpole/lts-spread" and "noise" in record["why"]
    capsys.readouterr()
    for bad, says in ((["--variant", "wide"], "no recipe variant 'lts-wide' for env "
                                              "'cartpole'; variants: cartpole/lts-spread"),
                      (["--variant", "spread", "--recipe", "none"], "not with --recipe none")):
        assert main(["train", "--env", "cartpole", "--algo", "lts", *bad,
                     "--out", str(tmp_path / "bad"), *TINY]) == 2
        assert says in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
