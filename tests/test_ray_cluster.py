"""Grids on a real Ray cluster: ``ray start --head`` on a free port, then ``ship`` and ``table1``
through ``--ray-address``, and jobs that see only the files sent to them."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from skilllib import SkillLibrary, pretrained
from skilllib.cli import main
from skilllib.parallel import Executor, Job, LibraryPart

pytest.importorskip("ray")
#: on one test worker, with every other test that runs Ray: `ray stop --force` ends them all
pytestmark = pytest.mark.xdist_group("ray")

TINY_SET = ["--set", "total_steps=300", "--set", "learning_starts=100", "--set", "batch_size=32",
            "--set", "n_envs=2", "--set", "buffer_size=1000"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A local Ray cluster of two CPUs, started as a user would start one, stopped after."""
    ray_bin = Path(sys.executable).with_name("ray")
    port = _free_port()
    temp = tmp_path_factory.mktemp("ray")
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    for _ in (1, 2):  # a first start on a loaded machine can miss Ray's own deadlines
        started = subprocess.run([str(ray_bin), "start", "--head", f"--port={port}",
                                  "--num-cpus=2", "--include-dashboard=false",
                                  f"--temp-dir={temp}", "--disable-usage-stats"],
                                 capture_output=True, text=True, env=env, timeout=120)
        if started.returncode == 0:
            break
        subprocess.run([str(ray_bin), "stop", "--force"], capture_output=True, env=env,
                       timeout=120)
    else:
        pytest.fail(f"ray start failed twice (exit {started.returncode}):\n"
                    f"{started.stdout[-2000:]}\n{started.stderr[-2000:]}")
    try:
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([str(ray_bin), "stop", "--force"], capture_output=True, env=env,
                       timeout=120)


def _where(library_root: str, out: str) -> dict:
    """A job that reports what it was given: its library copy's contents and its out folder."""
    Path(out, "made-on-the-worker.txt").write_text("hello")
    root = Path(library_root)
    return {"root": library_root, "pid": os.getpid(),
            "files": sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())}


def test_a_job_sees_only_the_versions_sent_and_its_files_come_back(cluster, tmp_path):
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # tests/ is no package
    source = pretrained()
    part = LibraryPart(source.root, [("pendulum/lts", source.resolve("pendulum/lts"))])
    out = tmp_path / "out"
    out.mkdir()
    (out / "kept.txt").write_text("the driver's")
    [got] = Executor("ray", 1, cluster).run([Job(_where, reads={"library_root": part},
                                                 writes=out)])
    assert got["pid"] != os.getpid()
    assert not got["root"].startswith(str(source.root))  # a copy, not the driver's path
    version = source.resolve("pendulum/lts")
    assert {f.split("/")[2] for f in got["files"] if f.count("/") >= 3} == {str(version)}
    assert all(f.startswith("pendulum/lts/") for f in got["files"])
    assert (out / "made-on-the-worker.txt").read_text() == "hello"
    assert (out / "kept.txt").read_text() == "the driver's"


def _square_or_fail(x: int) -> int:
    if x == 2:
        raise ValueError(f"job of {x} failed on purpose")
    return x * x


def test_a_failed_job_on_the_cluster_stops_none_of_the_others(cluster):
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # tests/ is no package
    done = {}
    jobs = [Job(_square_or_fail, {"x": x}) for x in range(4)]
    with pytest.raises(ValueError, match="job of 2 failed on purpose") as caught:
        Executor("ray", 2, cluster).run(jobs, on_done=lambda i, r: done.__setitem__(i, r))
    assert done == {0: 0, 1: 1, 3: 9}
    assert caught.value.__notes__[-1] == "1 of 4 jobs failed (job 2); the others ran to their end"


@pytest.mark.slow
def test_ship_two_seeds_and_table1_on_the_cluster(cluster, tmp_path, capsys):
    root = tmp_path / "lib"
    assert main(["ship", "--env", "pendulum", "--algo", "diayn", "--seeds", "0,1",
                 "--executor", "ray", "--ray-address", cluster, "--jobs", "2", "--quiet",
                 "--library", str(root), *TINY_SET]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.strip().splitlines()]
    assert sorted((r["version"], r["seed"]) for r in rows) == [(1, 0), (2, 1)]
    lib = SkillLibrary(root)
    for version in (1, 2):
        assert lib.verify("pendulum/diayn", version)["ok"]
        manifest = lib.manifest("pendulum/diayn", version)
        assert manifest["training"]["steps"] == 300
        assert 0.0 <= manifest["metrics"]["heldout_discriminator_accuracy"] <= 1.0
        assert manifest["metrics"]["judge_references"] > 0  # measured on the worker
        assert manifest["metrics"]["env_steps"] == 300

    out = tmp_path / "table1"
    assert main(["table1", "--envs", "pendulum", "--trials", "1", "--quick", "--quiet",
                 "--ray-address", cluster, "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    cells = report["envs"]["pendulum"]["cells"]
    assert {(c["algorithm"], c["controller"]) for c in cells} == {
        (a, c) for a in ("lts", "diayn") for c in ("random", "smooth", "master")}
    assert all(c["trials"] == 12 for c in cells)  # 12 ordered pairs x 1 trial
    assert report["envs"]["pendulum"]["executor"] == "ray"
    records = report["envs"]["pendulum"]["records"]
    assert len(records) == 2 * 3 * 12 and {r["success"] for r in records} <= {True, False}
