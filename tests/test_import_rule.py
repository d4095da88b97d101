"""The border between the drone and the world: the onboard stack imports neither the
simulator nor torch (nor the training tools), at the top of a module or inside a function;
the messages and ports at the bottom import nothing of the flight program."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

RACER = Path(__file__).resolve().parent.parent / "racer"
ONBOARD = ("vision", "estimation", "control", "flight")
FORBIDDEN = ("racer.sim", "torch", "racer.training", "tensorflow")


def imports(path: Path) -> list[tuple[int, str]]:
    """Every module a file imports: plain and from-imports (relative ones resolved against its
    package), __import__ and importlib.import_module with a constant name."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = ".".join(path.relative_to(RACER.parent).with_suffix("").parts[:-1])
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
                out += [(node.lineno, name)] + [(node.lineno, f"{name}.{a.name}") for a in node.names]
            elif node.module:
                out.append((node.lineno, node.module))
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            f = node.func
            if getattr(f, "id", None) == "__import__" or getattr(f, "attr", None) == "import_module":
                out.append((node.lineno, str(node.args[0].value)))
    return out


def test_the_rule_sees_relative_and_dynamic_imports(tmp_path):
    probe = RACER / "flight" / "_probe_import_rule.py"
    probe.write_text("from ..sim import world\nimport importlib\nimportlib.import_module('torch')\n")
    try:
        names = [n for _, n in imports(probe)]
    finally:
        probe.unlink()
    assert "racer.sim" in names and "racer.sim.world" in names and "torch" in names


@pytest.mark.parametrize("package", ONBOARD)
def test_the_onboard_stack_imports_neither_the_simulator_nor_torch(package):
    offenders = []
    for path in sorted((RACER / package).rglob("*.py")):
        for line, name in imports(path):
            if any(name == f or name.startswith(f + ".") for f in FORBIDDEN):
                offenders.append(f"{path.relative_to(RACER.parent)}:{line} imports {name}")
    assert offenders == []


def test_the_bottom_of_the_house_imports_no_flight_code():
    for name in ("messages.py", "ports.py", "geometry.py", "track.py", "camera.py", "errors.py", "config.py"):
        mods = [m for _, m in imports(RACER / name)]
        assert not [m for m in mods if m.startswith(("racer.flight", "racer.sim", "racer.vision", "racer.control", "racer.estimation"))], name


def test_flying_code_loads_without_the_simulator_or_torch_in_the_process():
    code = ("import sys, racer.flight.onboard, racer.flight.realtime, racer.flight.lockstep, racer.flight.log, racer.flight.sources, "
            "racer.vision.runtime, racer.vision.pipeline; "
            "bad = [m for m in sys.modules if m == 'torch' or m.startswith(('racer.sim', 'racer.training', 'torch.'))]; print(bad); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
