"""docs/downstream.md runs as it is written (its python blocks, in order, in one namespace)."""

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "downstream.md"


def test_the_downstream_tutorial_runs(tmp_path, monkeypatch, capsys):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 5
    task_lines = blocks[0].split("class PendulumSpeedSchedule")[1].split("gym.register")[0]
    assert len(task_lines.strip().splitlines()) < 40  # a new task in under 40 lines
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "tutorial"}
    for block in blocks:
        exec(compile(block, str(DOC), "exec"), namespace)
    out = capsys.readouterr().out
    assert "pretraining steps" in out and "master success" in out
    curve = namespace["result"]["curve"]
    assert [p["steps"] for p in curve] == [2000, 8000]
    # a success is the share of 10 episodes' segments (4 each) that succeeded
    assert all(abs(p["success"] * 40 - round(p["success"] * 40)) < 1e-9 for p in curve)
    # the evaluation of section 3 is the curve's last point: the same policy, the same seeds
    assert abs(sum(namespace["trained"]["success"]) / 10 - curve[-1]["success"]) < 1e-9
    # section 4: each target's best primitive alone, one line per target
    held = namespace["held"]
    assert held["labels"] == ["-4.0", "-2.0", "2.0", "4.0"] and held["episodes"] == 10
    assert out.count("the best primitive alone succeeds") == 4
    # section 5: the three baselines, each evaluated on the held-out episodes
    found = namespace["library_baselines"](namespace["skills"],
                                           "tutorial/PendulumSpeedSchedule-v0",
                                           namespace["choose_on"], namespace["held_out"])
    assert set(found) == {"random", "best-primitive", "oracle"}
    assert all(len(b["episode_success"]) == 10 for b in found.values())
    # the primitive chosen on choose_on, held alone on the held-out episodes, scores what
    # section 4's coverage measured for it there
    chosen = found["best-primitive"]["chosen"]["primitive"]
    assert found["best-primitive"]["success"] == held["success"][chosen]
    assert out.count("oracle ") == 1
