import json

import pytest

from skilllib.cli import main

TINY = ["--steps", "200", "--learning-starts", "100", "--batch-size", "32", "--n-envs", "2",
        "--buffer-size", "1000", "--tensorboard", "false", "--progress", "false"]


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--env", "acrobot"], "'acrobot'"),
        (["--skills", "1"], "got 1"),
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
    for option in ("--skills", "--mixes", "--relabel-fraction", "--disc-updates", "--algo"):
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
    assert main(["train", "--resume", str(out), "--steps", "300", "--progress", "false"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["time/total_timesteps"] == 300
