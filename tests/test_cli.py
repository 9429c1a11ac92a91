import json
import subprocess
import sys

import pytest

from skilllib.cli import main
from skilllib.store import SkillLibrary

TINY = ["--steps", "200", "--learning-starts", "100", "--batch-size", "32", "--n-envs", "4",
        "--buffer-size", "1000", "--no-tensorboard", "--no-progress"]


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--env", "acrobot"], "'acrobot'"),
        (["--num-skills", "1"], "got 1"),
        (["--mixes", "0.25,1.0"], "mix 1.0"),
        (["--mixes", "0"], "mix 0.0"),
        (["--alpha", "-0.5"], "got -0.5"),
        (["--steps", "0"], "got 0"),
        (["--steps", "-10"], "got -10"),
        (["--algo", "vic"], "'vic'"),
    ],
)
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys, args, needle):
    out = tmp_path / "run"
    code = main(["train", "--out", str(out), *args])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and needle in err
    assert not out.exists()


def test_help_lists_every_field_with_its_docstring(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for option in ("--num-skills", "--mixes", "--relabel-fraction", "--disc-updates", "--algo",
                   "--tensorboard | --no-tensorboard", "--executor", "--jobs"):
        assert option in text
    assert "hindsight relabelling" in text


def test_train_then_resume(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--env", "cartpole", "--algo", "diayn", "--out", str(out), *TINY]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["time/total_timesteps"] == 200
    config = json.loads((out / "config.json").read_text())
    assert config["env"] == "cartpole" and config["algorithm"] == "diayn"
    # a second plain run into the same folder is refused, --resume continues it
    assert main(["train", "--out", str(out), *TINY]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["train", "--resume", str(out), "--steps", "300", "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["time/total_timesteps"] == 300


def test_train_seeds_in_parallel_processes(tmp_path, capsys):
    out = tmp_path / "seeds"
    args = ["train", "--env", "pendulum", "--out", str(out), "--seeds", "3,5", "--jobs", "2", *TINY]
    assert main(args) == 0
    rows = _json_lines(capsys.readouterr().out)
    assert sorted(r["seed"] for r in rows) == [3, 5]
    for seed in (3, 5):
        config = json.loads((out / f"seed{seed}" / "config.json").read_text())
        assert config["seed"] == seed and config["total_steps"] == 200
        assert (out / f"seed{seed}" / "checkpoint" / "model.pt").is_file()
    # the same seed trained alone in this process gives the same numbers
    alone = tmp_path / "alone"
    assert main(["train", "--env", "pendulum", "--out", str(alone), "--seed", "5", *TINY]) == 0
    single = _json_lines(capsys.readouterr().out)[-1]
    parallel = next(r for r in rows if r["seed"] == 5)
    assert single["train/discriminator_loss"] == parallel["train/discriminator_loss"]
    # refused before anything is written
    assert main(args) == 2 and "--overwrite" in capsys.readouterr().err
    assert main(["train", "--out", str(tmp_path / "x"), "--seeds", "1,1", *TINY]) == 2
    assert main(["train", "--out", str(tmp_path / "x"), "--seeds", "1,2", "--seed", "3",
                 *TINY]) == 2
    assert main(["train", "--out", str(tmp_path / "x"), "--seeds", "1,2", "--jobs", "0",
                 *TINY]) == 2
    assert not (tmp_path / "x").exists()


def _json_lines(text):
    return [json.loads(line) for line in text.strip().splitlines()]


def test_export_library_and_run_commands(tmp_path, capsys):
    run = tmp_path / "run"
    lib = tmp_path / "lib"
    assert main(["train", "--env", "pendulum", "--out", str(run), *TINY]) == 0
    capsys.readouterr()
    assert main(["export", str(run), "--library", str(lib), "--name", "pendulum/lts",
                 "--alias", "stable"]) == 0
    assert _json_lines(capsys.readouterr().out)[-1]["version"] == 1
    assert main(["export", str(run), "--library", str(lib), "--name", "pendulum/lts"]) == 0
    capsys.readouterr()
    assert main(["library", "list", "--library", str(lib)]) == 0
    (entry,) = _json_lines(capsys.readouterr().out)
    assert entry == {"name": "pendulum/lts", "versions": [1, 2],
                     "aliases": {"latest": 2, "stable": 1}}
    assert main(["library", "show", "pendulum/lts@stable", "--library", str(lib)]) == 0
    assert json.loads(capsys.readouterr().out)["version"] == 1
    assert main(["library", "alias", "pendulum/lts", "stable", "2", "--library", str(lib)]) == 0
    capsys.readouterr()
    assert main(["library", "verify", "--library", str(lib)]) == 0
    assert [r["ok"] for r in _json_lines(capsys.readouterr().out)] == [True, True]
    assert main(["run", "pendulum/lts@1", "--library", str(lib), "--skill", "2",
                 "--episodes", "2"]) == 0
    episodes = _json_lines(capsys.readouterr().out)
    assert [e["episode"] for e in episodes] == [0, 1]
    assert episodes[0]["steps"] == 250 and "sin(angle)" in episodes[0]["features"]
    # a version checked in a scratch library promoted into another one (made on demand)
    assert main(["library", "copy", "pendulum/lts@stable", "--from", str(lib),
                 "--library", str(tmp_path / "main"), "--alias", "best"]) == 0
    copied = json.loads(capsys.readouterr().out)
    assert (copied["version"], copied["copied_from"]["version"]) == (1, 2)
    assert SkillLibrary(tmp_path / "main").aliases("pendulum/lts") == {"latest": 1, "best": 1}
    assert main(["library", "copy", "pendulum/lts", "--from", str(tmp_path / "nope"),
                 "--library", str(tmp_path / "main")]) == 2
    assert "nope" in capsys.readouterr().err

    # a corrupted file: verify reports it and exits 1; bad references exit 2 with one line
    policy = lib / "pendulum" / "lts" / "2" / "policy.onnx"
    policy.write_bytes(policy.read_bytes()[:-1] + b"\x00")
    assert main(["library", "verify", "pendulum/lts@2", "--library", str(lib)]) == 1
    assert _json_lines(capsys.readouterr().out)[0]["ok"] is False
    assert main(["run", "pendulum/lts@9", "--library", str(lib)]) == 2
    assert main(["run", "../etc@1", "--library", str(lib)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "no version 9" in err and "'..'" in err


def test_meta_train_and_run_commands(tmp_path, capsys, published):
    lib, _ = published
    out = tmp_path / "meta"
    assert main(["meta", "train", "--library", str(lib.root), "--skills", "pendulum/lts@1",
                 "--mode", "weights", "--decisions", "128", "--n-envs", "2", "--hold", "10",
                 "--horizon", "40", "--window", "20", "--warmup", "10", "--out", str(out),
                 "--pool", "4", "--name", "pendulum/cli-master"]) == 0
    summary = _json_lines(capsys.readouterr().out)[-1]
    assert summary["skills"] == "pendulum/lts@1" and summary["version"] == 1  # a new name
    assert summary["steps"] == 128 and lib.manifest("pendulum/cli-master", 1)["mode"] == "weights"
    assert main(["meta", "run", "--library", str(lib.root), "--skills", "pendulum/lts@1",
                 "--meta", "pendulum/cli-master", "--episodes", "2", "--hold", "10",
                 "--horizon", "40", "--window", "20", "--warmup", "10", "--start", "0",
                 "--target", "3"]) == 0
    rows = _json_lines(capsys.readouterr().out)
    assert [r["decisions"] for r in rows] == [4, 4]
    assert rows[0]["target"] == 3 and abs(sum(rows[0]["final_posterior"]) - 1) < 1e-3
    assert main(["meta", "run", "--library", str(lib.root), "--skills", "pendulum/lts@1",
                 "--controller", "smooth", "--start", "1", "--target", "1"]) == 2
    assert "start and target must differ" in capsys.readouterr().err


@pytest.mark.slow
def test_meta_ship_trains_judges_and_publishes_a_master_per_version(tmp_path, capsys, trained):
    from skilllib import SkillLibrary

    lib = SkillLibrary(tmp_path / "lib")
    _, exported = trained("pendulum")
    for _ in range(2):
        lib.publish(exported, "pendulum/lts")
    assert main(["meta", "ship", "--env", "pendulum", "--algo", "lts", "--library",
                 str(lib.root), "--versions", "2", "--decisions", "64", "--trials", "1",
                 "--jobs", "1"]) == 0
    rows = _json_lines(capsys.readouterr().out)
    assert [(r["name"], r["version"], r["skills"]) for r in rows] == [
        ("pendulum/lts-master", 1, "pendulum/lts@2")]
    assert rows[0]["recipe"] in ("plain", "residual", "smooth")
    manifest = lib.manifest("pendulum/lts-master", 1)
    assert manifest["mode"] == "path" and manifest["skills"]["version"] == 2
    metrics = manifest["metrics"]
    assert metrics["trials"] == 12 and metrics["trial_seed"] == 3_000_000
    assert set(metrics["per_pair_success_pct"]) == {f"{i}->{j}" for i in range(4)
                                                    for j in range(4) if i != j}
    # 12 trials, one per ordered pair: the success is the pairs' mean, inside its interval
    pairs = list(metrics["per_pair_success_pct"].values())
    assert set(pairs) <= {0.0, 100.0}
    assert metrics["success_pct"] == pytest.approx(sum(pairs) / 12)
    low, high = metrics["wilson95_pct"]
    assert low <= metrics["success_pct"] <= high and metrics["train_seconds"] > 0
    assert manifest["training"]["curve"][0]["decisions"] == 0
    # the shipped recipe: a plain, a residual and the smooth controller's master, the one best
    # on validation trials (a tie goes to the residual, then the smooth controller)
    recipe = manifest["recipe"]
    assert recipe["asked"] == "select" and recipe["name"] in ("plain", "residual", "smooth")
    validation = recipe["selection"]["candidates"]
    assert set(validation) == {"plain", "residual", "smooth"} and (
        recipe["selection"]["trial_seed"] == 5_000_000)
    assert recipe["selection"]["trials_per_pair"] == 1  # no more than the held-out trials
    assert validation[recipe["name"]] == max(validation.values())
    best = [n for n in ("residual", "smooth", "plain") if validation[n] == max(validation.values())]
    assert recipe["name"] == best[0]
    assert manifest["training"]["config"]["residual"] == (recipe["name"] != "plain")
    assert (manifest["training"]["steps"] == 0) == (recipe["name"] == "smooth")
    assert main(["meta", "ship", "--env", "pendulum", "--algo", "lts", "--library",
                 str(lib.root), "--versions", "7"]) == 2
    assert "has no versions [7]" in capsys.readouterr().err
    # a recipe variant's library (ENV/ALGO-VARIANT): its masters in its algorithm's mode
    lib.publish(exported, "pendulum/lts-wide")
    assert main(["meta", "ship", "--env", "pendulum", "--algo", "lts", "--variant", "wide",
                 "--library", str(lib.root), "--recipe", "smooth", "--trials", "1",
                 "--jobs", "1"]) == 0
    rows = _json_lines(capsys.readouterr().out)
    assert [(r["name"], r["skills"]) for r in rows] == [("pendulum/lts-wide-master",
                                                         "pendulum/lts-wide@1")]
    assert lib.manifest("pendulum/lts-wide-master", 1)["mode"] == "path"
    assert main(["meta", "ship", "--env", "pendulum", "--algo", "lts", "--variant", "narrow",
                 "--library", str(lib.root)]) == 2
    assert "no published versions of pendulum/lts-narrow" in capsys.readouterr().err


def test_library_copy_as_recipe_checks_the_config_and_restates_the_recipe(tmp_path, capsys,
                                                                           trained):
    import shutil

    from skilllib.train.recipes import config_from_recipe, recipe

    _, exported = trained("pendulum")
    scratch = SkillLibrary(tmp_path / "scratch")
    scratch.publish(exported, "pendulum/lts")  # a tiny run: not the recipe
    target = ["--library", str(tmp_path / "main")]
    assert main(["library", "copy", "pendulum/lts@1", "--from", str(scratch.root),
                 "--as-recipe", *target]) == 2
    err = capsys.readouterr().err
    assert "not trained as the pendulum/lts recipe stands" in err and "total_steps 300" in err
    assert not (tmp_path / "main").exists()
    # the same files with the recipe's own config (as a run of the recipe would record)
    shutil.copytree(exported, tmp_path / "as-recipe")
    fields = json.loads((tmp_path / "as-recipe" / "export.json").read_text())
    seed = fields["training"]["config"]["seed"]
    fields["training"]["config"] = config_from_recipe("pendulum", "lts", seed=seed,
                                                      tensorboard=False).to_dict()
    fields["recipe"] = {"name": "pendulum/lts", "why": "a probe", "prior": None, "settings": {},
                        "overrides": {"tensorboard": False, "total_steps": 100_000}}
    (tmp_path / "as-recipe" / "export.json").write_text(json.dumps(fields))
    scratch.publish(tmp_path / "as-recipe", "pendulum/lts")
    assert main(["library", "copy", "pendulum/lts@2", "--from", str(scratch.root),
                 "--as-recipe", *target]) == 0
    capsys.readouterr()
    manifest = SkillLibrary(tmp_path / "main").manifest("pendulum/lts", 1)
    found = recipe("pendulum", "lts")
    assert (manifest["recipe"]["why"], manifest["recipe"]["prior"]) == (found.why, found.prior)
    assert manifest["recipe"]["overrides"] == {"tensorboard": False}  # total_steps is the recipe's
    assert manifest["copied_from"]["recipe"]["why"] == "a probe"


def test_a_closed_output_pipe_ends_the_command_quietly():
    # ``skilllib ... | head``: the reader goes away while the command still prints
    script = ("import sys\nfrom skilllib.cli.usage import report_errors\n"
              "def run():\n    for _ in range(200_000):\n        print('x' * 80)\n    return 0\n"
              "sys.exit(report_errors(run))\n")
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    assert proc.stdout.readline() == b"x" * 80 + b"\n"
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 1
    assert "Traceback" not in err and "BrokenPipe" not in err, err
