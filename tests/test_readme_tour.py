"""The README's command tour runs as written, in order, in an empty folder (a fresh clone's
working directory), with tiny budgets added: every line must succeed."""

import json
import re
import shlex
from pathlib import Path

import pytest

from skilllib import SkillLibrary, pretrained
from skilllib.cli import main

ROOT = Path(__file__).resolve().parents[1]
TINY_TRAIN = ["--steps", "300", "--learning-starts", "100", "--batch-size", "32", "--n-envs", "4",
              "--buffer-size", "1000", "--no-tensorboard", "--no-progress"]
TINY_SET = [a for k, v in (("total_steps", 300), ("learning_starts", 100), ("batch_size", 32),
                           ("n_envs", 4), ("buffer_size", 1000)) for a in ("--set", f"{k}={v}")]
#: what each tour command gets so that it runs in seconds: (words it starts with, numbers to
#: replace, options to add); a tour line that matches none fails the test
TINY = [
    (("library", "list"), {}, []),
    (("run",), {}, []),
    (("train", "--resume"), {"150000": "600"}, ["--no-progress"]),
    (("train", "--help"), {}, []),
    (("train",), {}, TINY_TRAIN),
    (("export",), {}, []),
    (("library", "verify"), {}, []),
    (("library", "copy"), {}, []),
    (("ship",), {}, [*TINY_SET, "--quiet"]),
    (("meta", "ship"), {}, ["--decisions", "32", "--trials", "1"]),
    (("table1",), {"20": "1"}, ["--envs", "pendulum", "--quick", "--quiet"]),
    (("downstream",), {}, ["--tasks", "skilllib/PendulumModeSchedule-v0", "--methods",
                           "lts-select", "--budget", "1000", "--episodes", "2", "--quiet"]),
]


def tour_lines() -> list[str]:
    """The commands of the README's "The command line" block, comments stripped."""
    text = (ROOT / "README.md").read_text()
    block = re.search(r"## The command line\n+```bash\n(.*?)```", text, re.S)
    assert block, "README.md has no command tour"
    return [line.split("  #")[0].strip() for line in block.group(1).splitlines()
            if line.strip() and not line.startswith("#")]


def _tiny(words: list[str]) -> list[str]:
    for start, replace, extra in TINY:
        if tuple(words[: len(start)]) == start:
            return [replace.get(w, w) for w in words] + extra
    raise AssertionError(f"the tour line 'skilllib {' '.join(words)}' has no tiny budget here")


@pytest.mark.slow
def test_every_tour_command_runs_as_written_in_order(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SKILLLIB_LIBRARY", str(tmp_path / "user-library"))
    lines = tour_lines()
    assert len(lines) >= 10
    for line in lines:
        words = shlex.split(line)
        assert words[0] == "skilllib", line
        args = _tiny(words[1:])
        if "--help" in args:
            with pytest.raises(SystemExit) as done:
                main(args)
            assert done.value.code == 0, line
        else:
            assert main(args) == 0, (line, capsys.readouterr().err[-2000:])
        capsys.readouterr()
    libs = SkillLibrary(tmp_path / "libs")
    assert libs.versions("pendulum/lts") == [1, 2]  # exported, then copied from scratch
    assert libs.aliases("pendulum/lts")["stable"] == 1
    assert len(libs.versions("pendulum/lts-master")) == 2  # one judged master per version
    assert SkillLibrary(tmp_path / "scratch").versions("pendulum/lts") == [1, 2, 3]
    # the tour's table1 judged every shipped seed of pendulum without training anything
    report = json.loads((tmp_path / "reports" / "table1" / "report.json").read_text())
    assert set(report["envs"]) == {"pendulum"}
    pendulum = report["envs"]["pendulum"]
    assert {(c["algorithm"], c["controller"]) for c in pendulum["cells"]} == {
        (a, c) for a in ("lts", "diayn") for c in ("random", "smooth", "master")}
    shipped = pretrained()
    for algorithm in ("lts", "diayn"):
        versions = shipped.versions(f"pendulum/{algorithm}")
        library = pendulum["libraries"][algorithm]
        assert library["versions"] == versions
        for cell in (c for c in pendulum["cells"] if c["algorithm"] == algorithm):
            assert cell["trials"] == len(versions) * 12  # 12 ordered pairs x 1 trial each
            assert set(cell["judge_purity"]) == {f"pendulum/{algorithm}@{v}" for v in versions}
        assert len(library["masters"]) == len(versions)
        for skills, master in library["masters"].items():  # each seed's own master
            number = int(master.split("@")[1])
            assert shipped.manifest(f"pendulum/{algorithm}-master", number)["skills"][
                "version"] == int(skills.split("@")[1])
    assert not (tmp_path / "reports" / "table1" / "library").exists() or not any(
        (tmp_path / "reports" / "table1" / "library").iterdir())  # nothing had to be trained
    assert (tmp_path / "reports" / "downstream" / "report.json").is_file()
    assert not (tmp_path / "user-library").exists()  # every writing command named its library
