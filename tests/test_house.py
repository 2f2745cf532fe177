"""The house's rules, read from the source (no import of the project is needed): the
packages of ``common/`` stand in layers and import only downwards, no private name is
imported across modules, and no module loads plug-ins when it is imported."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# common's packages, bottom first: each imports only packages before it (at module level
# or inside a function alike). The math is below config; config (the schema, built from
# the tables) is above the math; the assembly wing (a run's set-up, then a fleet's pairs)
# is the top.
LAYERS = (
    "core",
    "world",
    "security",
    "net",
    "arm",
    "base",
    "compiled",
    "planning",
    "control",
    "sim",
    "perception",
    "config",
    "io",
    "ros2",
    "assembly",
    "fleet",
)


def _modules(*folders):
    for folder in folders:
        for path in sorted((ROOT / folder).rglob("*.py")):
            if "__pycache__" not in path.parts:
                yield path


def _imports(tree):
    """``(module imported, names, line)`` of every absolute import, at any depth."""
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            yield node.module, [a.name for a in node.names], node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, [], node.lineno


def _package(path: Path) -> str | None:
    parts = path.relative_to(ROOT / "common").parts
    return parts[0] if len(parts) > 1 else None


def test_common_packages_import_only_downwards():
    up, unknown = set(), set()
    for path in _modules("common"):
        pkg = _package(path)
        if pkg is None:
            continue
        if pkg not in LAYERS:
            unknown.add(pkg)
            continue
        for module, _, _line in _imports(ast.parse(path.read_text())):
            parts = module.split(".")
            if parts[0] != "common" or len(parts) < 2 or parts[1] == pkg:
                continue
            if parts[1] not in LAYERS:
                unknown.add(parts[1])
            elif LAYERS.index(parts[1]) > LAYERS.index(pkg):
                up.add((str(path.relative_to(ROOT)), parts[1]))
    assert not unknown, f"packages without a layer: {sorted(unknown)} (add them to LAYERS)"
    assert sorted(up) == [], "imports that run back up"


def test_only_the_assembly_wing_reads_the_scenario_module():
    """Of common, only the assembly wing (a run's set-up and a fleet's pairs; config
    itself) imports common.config; the coordinator and the agents may."""
    found = []
    for path in _modules("common"):
        if _package(path) not in ("assembly", "fleet", "config"):
            for module, _, line in _imports(ast.parse(path.read_text())):
                if module.startswith("common.config"):
                    found.append(f"{path.relative_to(ROOT)}:{line}")
    assert found == []


def test_no_private_name_is_imported_across_modules():
    found = []
    for path in _modules("common", "coordinator", "agents"):
        for module, names, line in _imports(ast.parse(path.read_text())):
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    found.append(f"{path.relative_to(ROOT)}:{line} {module}.{n}")
    assert found == []


def test_no_module_loads_plugins_at_import():
    found = []
    for path in _modules("common", "coordinator", "agents"):
        for node in ast.parse(path.read_text()).body:  # the module's own statements
            call = node.value if isinstance(node, ast.Expr) else None
            if isinstance(call, ast.Call):
                f = call.func
                name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                if name == "load_plugins":
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert found == []


def test_tables_ask_for_entry_points_only_when_first_asked():
    """Importing every table's package reads no entry point; the first question reads them
    all, once for every table (while sys.path is the same); asking a table to load its
    plugins reads them again (a package installed since)."""
    code = """
import importlib.metadata as md
asked = []
real = md.entry_points
md.entry_points = lambda **kw: asked.append(kw.get("group")) or real(**kw)
import common.base, common.control.laws, common.net.faults, common.perception.sensing
import common.config.schema
assert asked == [], asked
assert "unicycle" in common.base.TABLE.names()
assert asked == [None], asked
common.perception.sensing.TABLE.names(), common.net.faults.TABLE.names()
assert asked == [None], asked
common.base.TABLE.load_plugins()
assert asked == [None, None], asked
"""
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr


def test_the_math_packages_take_no_scenario():
    """No function of the math packages has a scenario parameter (``sc``) or reads one:
    they are handed typed objects (parameters, gains, timing, the arm) by the assembly."""
    math = ("arm", "base", "compiled", "control", "net", "perception", "planning")
    found = []
    for pkg in math:
        for path in _modules(f"common/{pkg}"):
            tree = ast.parse(path.read_text())
            # a record's field that carries the scenario on to the drivers is not a reading
            fields = {id(n.target) for n in ast.walk(tree) if isinstance(n, ast.AnnAssign)}
            for node in ast.walk(tree):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    args = node.args.posonlyargs + node.args.args + node.args.kwonlyargs
                    if any(a.arg == "sc" for a in args):
                        found.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}")
                elif isinstance(node, ast.Name) and node.id == "sc" and id(node) not in fields:
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno} sc")
    assert found == []
