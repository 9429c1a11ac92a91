"""The folders are the architecture: import arrows run one way (DESIGN.md "Layout")."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("skilllib", "meta", "export", "evaluation")


def _module(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports() -> dict[str, set[str]]:
    """Every project module and the project modules it imports (anywhere in the file)."""
    graph = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            found = set()
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    found |= {a.name for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    found.add(node.module)
            graph[_module(path)] = {m for m in found if m.split(".")[0] in (*PACKAGES, "torch", "onnx", "stable_baselines3")}
    return graph


def _is(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def test_runtime_imports_no_training_cli_or_consumers():
    for module, deps in _imports().items():
        if _is(module, "skilllib") and not _is(module, "skilllib.train") and not _is(
                module, "skilllib.cli"):
            bad = {d for d in deps if any(_is(d, p) for p in (
                "skilllib.train", "skilllib.cli", "meta", "export", "evaluation", "torch",
                "onnx", "stable_baselines3"))}
            # publish and verify check ONNX files, importing onnx inside them; the seeding
            # helper seeds torch where it is installed
            allowed = {"skilllib.store.publish": {"onnx"}, "skilllib.store.checks": {"onnx"},
                       "skilllib.seeding": {"torch"}}
            bad -= allowed.get(module, set())
            assert not bad, f"{module} imports {sorted(bad)}"


def test_only_the_cli_imports_meta_export_and_evaluation_from_skilllib():
    for module, deps in _imports().items():
        if _is(module, "skilllib") and not _is(module, "skilllib.cli"):
            bad = {d for d in deps if any(_is(d, p) for p in ("meta", "export", "evaluation"))}
            assert not bad, f"{module} imports {sorted(bad)}"


def test_meta_and_evaluation_never_import_the_training_stack():
    for module, deps in _imports().items():
        if _is(module, "meta") or _is(module, "evaluation"):
            bad = {d for d in deps if _is(d, "skilllib.train") or _is(d, "skilllib.cli")}
            if _is(module, "evaluation"):
                bad |= {d for d in deps if _is(d, "export")}
            assert not bad, f"{module} imports {sorted(bad)}"


def test_no_import_cycles():
    graph = _imports()
    modules = set(graph)

    def targets(module):
        # "from skilllib.train.config import X" points at skilllib.train.config
        return {d for d in graph[module] if d in modules and d != module}

    state: dict[str, int] = {}

    def visit(module, trail):
        state[module] = 1
        for dep in targets(module):
            # a package importing its own submodules is its __init__ re-exporting them
            if _is(dep, module):
                continue
            if state.get(dep) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*trail, dep]))
            if dep not in state:
                visit(dep, [*trail, dep])
        state[module] = 2

    for module in sorted(modules):
        if module not in state:
            visit(module, [module])


def test_import_skilllib_loads_neither_torch_nor_onnx():
    code = ("import sys, skilllib; from skilllib import SkillLibrary, SkillSet, pretrained; "
            "skills = pretrained().load('pendulum/lts'); "
            "print(sorted(m for m in ('torch', 'onnx', 'stable_baselines3') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_pool_workers_die_with_their_parent(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    parent = (
        "import multiprocessing, os, sys, time\n"
        "from concurrent.futures import ProcessPoolExecutor\n"
        "from skilllib.parallel.processes import die_with_parent\n"
        "if __name__ == '__main__':\n"
        "    ctx = multiprocessing.get_context('spawn')\n"
        "    with ProcessPoolExecutor(1, mp_context=ctx, initializer=die_with_parent) as pool:\n"
        "        print(pool.submit(os.getpid).result(), flush=True)\n"
        "        pool.submit(time.sleep, 60)\n"
        "        time.sleep(60)\n"
    )
    script = tmp_path / "parent.py"
    script.write_text(parent)
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    worker = int(proc.stdout.readline())
    os.kill(proc.pid, signal.SIGKILL)  # the parent gets no chance to shut its pool down
    proc.wait()
    for _ in range(100):
        try:
            os.kill(worker, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        os.kill(worker, signal.SIGKILL)
        raise AssertionError(f"worker {worker} outlived its killed parent")
