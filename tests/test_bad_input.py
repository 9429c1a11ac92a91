"""Every bad input a new user meets on day one: one line naming the bad value, exit status 2
(the command line) or a SkillLibraryError (the API), and nothing written."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from skilllib import (
    LibraryNotFoundError,
    ManifestError,
    MissingDependencyError,
    SkillLibrary,
    SkillLibraryError,
    pretrained,
)
from skilllib.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _one_line(capsys, needle: str) -> None:
    """One error line naming the value, last; before it only argparse's usage, if anything."""
    lines = capsys.readouterr().err.splitlines()
    errors = [line for line in lines if line.startswith("skilllib: error:")]
    assert len(errors) == 1 and lines[-1] == errors[0], lines
    usage = lines[:-1]
    assert not usage or (usage[0].startswith("usage: skilllib ")
                         and all(line.startswith(" ") for line in usage[1:])), lines
    assert needle in errors[0], lines


def _nothing_in(folder: Path) -> None:
    assert not folder.exists() or not any(folder.iterdir())


def test_table1_on_a_library_folder_that_does_not_exist(tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["table1", "--library", str(tmp_path / "typo"), "--out", str(out),
                 "--executor", "serial", "--quiet"]) == 2
    _one_line(capsys, "typo")
    _nothing_in(out)


def test_table1_on_a_library_without_an_envs_entries_refuses_unless_asked_to_train(
        tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    out = tmp_path / "report"
    assert main(["table1", "--library", str(tmp_path / "empty"), "--envs", "pendulum",
                 "--out", str(out), "--executor", "serial", "--quiet"]) == 2
    _one_line(capsys, "--train-missing")
    _nothing_in(out)


@pytest.mark.parametrize("args", [["library", "verify"], ["library", "list"],
                                  ["run", "pendulum/lts"]])
def test_library_commands_on_a_folder_that_does_not_exist(tmp_path, capsys, args):
    assert main([*args, "--library", str(tmp_path / "typo")]) == 2
    _one_line(capsys, "no skill library at")
    assert not (tmp_path / "typo").exists()


@pytest.mark.parametrize("value, needle", [("total_steps=abc", "total_steps must be an integer, "
                                                               "got 'abc'"),
                                           ("batch_size=32.5", "batch_size must be an integer, "
                                                               "got 32.5"),
                                           ("tensorboard=1", "tensorboard must be true or false"),
                                           ("disc_dims=[1.5]", "disc_dims must be a list of")])
@pytest.mark.parametrize("command", ["train", "ship"])
def test_set_values_are_checked_against_the_fields_type(tmp_path, capsys, value, needle,
                                                        command):
    out = tmp_path / "out"
    args = (["train", "--out", str(out)] if command == "train"
            else ["ship", "--env", "pendulum", "--algo", "lts", "--seeds", "0", "--library",
                  str(out)])
    assert main([*args, "--set", value]) == 2
    _one_line(capsys, needle)
    assert not out.exists()


def test_export_of_a_run_folder_that_does_not_exist(tmp_path, capsys):
    lib = tmp_path / "lib"
    assert main(["export", str(tmp_path / "NO_SUCH_DIR"), "--library", str(lib),
                 "--name", "pendulum/lts"]) == 2
    _one_line(capsys, "NO_SUCH_DIR")
    assert not lib.exists()


@pytest.fixture
def without_ray(monkeypatch):
    """find_spec answers that Ray is not installed (whether it is here or not)."""
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "ray" else find_spec(name, *a))


def test_ray_executor_without_ray(tmp_path, capsys, without_ray):
    assert main(["table1", "--envs", "pendulum", "--executor", "ray", "--out",
                 str(tmp_path / "r"), "--quiet"]) == 2
    _one_line(capsys, "pip install 'skilllib[ray]'")
    _nothing_in(tmp_path / "r")


def test_ray_executor_without_ray_in_the_api(without_ray):
    from skilllib.parallel import run_chunks

    with pytest.raises(MissingDependencyError, match="needs Ray"):
        run_chunks(len, [[1]], executor="ray")


@pytest.mark.parametrize("option", ["--trials", "--jobs"])
def test_table1_counts_must_be_positive(tmp_path, capsys, option):
    assert main(["table1", option, "0", "--out", str(tmp_path / "r"), "--quiet"]) == 2
    _one_line(capsys, "expected an integer > 0, got '0'")
    _nothing_in(tmp_path / "r")


def _copy_of_pendulum(tmp_path: Path) -> SkillLibrary:
    import shutil

    src = pretrained().root / "pendulum" / "lts"
    shutil.copytree(src, tmp_path / "lib" / "pendulum" / "lts")
    return SkillLibrary(tmp_path / "lib")


def test_a_corrupt_aliases_file_is_a_manifest_error(tmp_path, capsys):
    lib = _copy_of_pendulum(tmp_path)
    (lib.root / "pendulum" / "lts" / "aliases.json").write_text("{not json")
    with pytest.raises(ManifestError, match=r"aliases\.json"):
        lib.load("pendulum/lts", "stable")
    (lib.root / "pendulum" / "lts" / "aliases.json").write_text('{"stable": "two"}')
    with pytest.raises(ManifestError, match="'two'"):
        lib.aliases("pendulum/lts")
    assert main(["library", "show", "pendulum/lts@stable", "--library", str(lib.root)]) == 1
    _one_line(capsys, "aliases.json")


def test_a_corrupt_last_version_file_is_a_manifest_error(tmp_path, trained):
    lib = _copy_of_pendulum(tmp_path)
    (lib.root / "pendulum" / "lts" / ".last_version").write_text("ten\n")
    versions = lib.versions("pendulum/lts")
    with pytest.raises(ManifestError, match="'ten'"):
        lib.publish(trained("pendulum")[1], "pendulum/lts")
    assert lib.versions("pendulum/lts") == versions


def test_a_corrupt_export_file_is_a_manifest_error(tmp_path):
    source = tmp_path / "exported"
    source.mkdir()
    (source / "export.json").write_text("[1, 2")
    lib = SkillLibrary(tmp_path / "lib")
    with pytest.raises(ManifestError, match=r"export\.json"):
        lib.publish(source, "pendulum/lts")
    (source / "export.json").write_text("[1, 2]")
    with pytest.raises(ManifestError, match="expected a JSON dict, got list"):
        lib.publish(source, "pendulum/lts")
    assert not (tmp_path / "lib" / "pendulum").exists()


def test_reading_a_library_that_does_not_exist_in_the_api(tmp_path):
    lib = SkillLibrary(tmp_path / "typo")
    for call in (lib.names, lambda: lib.load("pendulum/lts")):
        with pytest.raises(LibraryNotFoundError, match="typo"):
            call()
    assert issubclass(LibraryNotFoundError, SkillLibraryError)


def test_load_takes_name_at_version_as_the_cli_does():
    lib = pretrained()
    assert lib.load("pendulum/lts@9").version == 9 == lib.load("pendulum/lts", 9).version
    stable = lib.aliases("pendulum/lts")["stable"]
    assert lib.load("pendulum/lts@stable").version == stable
    with pytest.raises(SkillLibraryError, match="names a version"):
        lib.load("pendulum/lts@9", 8)


@pytest.mark.parametrize("script, args", [("transition_pairs.py", ["pendulum/lts@99"]),
                                          ("master_reward.py", ["--skills", "pendulum/lts@99"])])
def test_bench_scripts_refuse_an_unknown_version_in_one_line(script, args):
    done = subprocess.run([sys.executable, str(ROOT / "bench" / script), *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 2, done.stderr
    versions = pretrained().versions("pendulum/lts")
    assert done.stderr.strip().splitlines() == [
        f"skilllib: error: 'pendulum/lts' has no version 99 (versions: {versions})"]
    assert done.stdout == ""
