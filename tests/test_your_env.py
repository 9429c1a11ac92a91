"""docs/your-env.md runs as it is written, in a fresh folder: its files written where their
titles say, its shell blocks run by bash, its python blocks run as scripts, each in a process of
its own (so the library is loaded in another process than the one that trained it)."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "your-env.md"
BLOCK = re.compile(r'```(python|bash)(?: title="([^"]+)")?\n(.*?)```', flags=re.S)


@pytest.mark.slow
def test_the_your_env_tutorial_runs_in_fresh_processes(tmp_path):
    blocks = BLOCK.findall(DOC.read_text())
    assert [kind for kind, title, _ in blocks if title] == ["python"] * 3
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    env.pop("PYTHONPATH", None)
    outputs = []
    for i, (kind, title, body) in enumerate(blocks):
        if title:
            path = tmp_path / title
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(body)
            continue
        script = tmp_path / f"block{i}.{'sh' if kind == 'bash' else 'py'}"
        script.write_text(body)
        command = ["bash", "-e", script.name] if kind == "bash" else [sys.executable, script.name]
        done = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=600)
        assert done.returncode == 0, f"block {i} failed:\n{body}\n{done.stderr[-3000:]}"
        outputs.append(done.stdout)
    # section 2: a recipe-free run records the default from the env's spaces as its recipe
    manifest = json.loads(next((tmp_path / "mylib" / "pointmass" / "lts").glob(
        "*/manifest.json")).read_text())
    assert manifest["env"]["spec"]["gym_id"] == "my_robots:PointMass-v0"
    assert manifest["env"]["spec"]["feature_dims"] == [0, 1]
    assert manifest["env"]["spec"]["horizon"] == 100
    assert manifest["recipe"]["why"].startswith("No recipe for my_robots:PointMass-v0")
    assert manifest["recipe"]["settings"]["hidden"] == 32  # 4 + 2 dims: the small width
    assert manifest["training"]["steps"] == 3000
    # section 3, in its own process: the env made from the manifest alone
    assert "gym_id='my_robots:PointMass-v0'" in outputs[1]
    assert "skill 0 took the point mass to" in outputs[1]
    # section 4: Table 1 for the user's env, its masters trained over copies of its skills
    report = json.loads((tmp_path / "report" / "report.json").read_text())
    cells = report["envs"]["pointmass"]["cells"]
    assert {(c["algorithm"], c["controller"]) for c in cells} == {
        (a, c) for a in ("lts", "diayn") for c in ("random", "smooth", "master")}
    assert all(c["trials"] == 12 for c in cells)  # 12 ordered pairs, 1 trial each
    for name in ("lts-master", "diayn-master"):  # each judged on no more trials than the table
        [master] = (tmp_path / "report" / "library" / "pointmass" / name).glob("*/manifest.json")
        metrics = json.loads(master.read_text())["metrics"]
        assert metrics["trials"] == 12, name
    # section 5: the user's task, each method's curve and each library's coverage
    downstream = json.loads((tmp_path / "downstream" / "report.json").read_text())
    methods = downstream["tasks"]["my_robots:TargetSchedule-v0"]["methods"]
    assert set(methods) == {"sac", "lts-select", "diayn-weights"}
    assert methods["lts-select"]["skills"][0].startswith("pointmass/lts@")
    assert methods["sac"]["curve"]["steps"][-1] == 2000
    # the task's own shortcut beside the generic ones, above the bar as the tutorial says
    shortcuts = downstream["tasks"]["my_robots:TargetSchedule-v0"]["shortcuts"]
    assert set(shortcuts["success"]) == {"random-actions", "constant-low", "constant-zero",
                                         "constant-high", "hold-left"}
    assert shortcuts["success"]["hold-left"] == 0.5 > shortcuts["bar"]
    assert "shortcuts above the bar 0.3: hold-left 0.50" in (
        tmp_path / "downstream" / "report.md").read_text()
