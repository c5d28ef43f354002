"""The package's import structure: no import cycle, and the light commands load no simulator.

The cycle check reads every ``import`` in rptc_pin (module level and inside functions alike: a
lazy import that closes a cycle is still a cycle) from the source, so it needs no import. The
package's own ``__init__`` is left out: it is the facade that names every public object.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "rptc_pin"
# what `--help` and `info` must not load: the compiler and every simulator module
HEAVY = ("numba", "rptc_pin.sim.simulate", "rptc_pin.sim.loop", "rptc_pin.plant.pinocchio",
         "rptc_pin.scenario.runner", "rptc_pin.sweeps.sweep", "rptc_pin.sweeps.worker")  # fmt: skip


def _modules() -> dict[str, tuple[Path, bool]]:
    mods = {}
    for f in PACKAGE.rglob("*.py"):
        parts = list(f.relative_to(ROOT).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        mods[".".join(parts[:-1] if is_pkg else parts)] = (f, is_pkg)
    return mods


def _imports(name: str, path: Path, is_pkg: bool, mods) -> set[str]:
    """The rptc_pin modules that module ``name`` imports anywhere in its source."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in mods else mod for a in node.names]
        for t in targets:
            if not t.startswith("rptc_pin"):
                continue
            while t not in mods:
                t = t.rsplit(".", 1)[0]
            if t not in (name, "rptc_pin"):
                out.add(t)
    return out


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_the_checker_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_rptc_pin_has_no_import_cycle():
    mods = _modules()
    graph = {m: _imports(m, f, p, mods) - {"rptc_pin"} for m, (f, p) in mods.items() if m != "rptc_pin"}
    graph = {m: {d for d in deps if d in graph} for m, deps in graph.items()}
    assert len(graph) > 20 and any(graph.values())  # it did read the package
    assert _cycles(graph) == []


@pytest.mark.parametrize("argv", [["--help"], ["info", "paper_2dof"], ["sweep", "--help"]])
def test_light_commands_load_neither_numba_nor_the_simulator(argv):
    code = (
        "import sys\n"
        "from rptc_pin.cli import main\n"
        "try:\n"
        f"    rc = main({argv!r})\n"
        "except SystemExit as exc:\n"  # argparse's --help
        "    rc = exc.code\n"
        f"print(rc, sorted(set({HEAVY!r}) & set(sys.modules)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120, check=True
    )
    assert out.stdout.splitlines()[-1] == "0 []", out.stdout[-2000:] + out.stderr[-2000:]


# --- layer rules on the same import graph -------------------------------------------------------

#: (importer prefix, forbidden prefixes, why): a module under the first may import none of the second.
LAYER_RULES = (
    ("rptc_pin.controllers", ("rptc_pin.plant", "rptc_pin.sim.loop", "rptc_pin.sim.simulate"),
     "a controller sees the nominal model only; the true plant and the loop are the simulator's"),
    ("rptc_pin.analysis", ("rptc_pin.plant",), "analysis reads logs, never the plant"),
    ("rptc_pin.model", ("rptc_pin.controllers", "rptc_pin.sim", "rptc_pin.scenario", "rptc_pin.sweeps"),
     "the model layer comes first in the data flow"),
    ("rptc_pin.design", ("rptc_pin.controllers", "rptc_pin.sim", "rptc_pin.scenario", "rptc_pin.sweeps"),
     "bounds are designed from models, before any law or run"),
)  # fmt: skip


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def layer_violations(graph: dict[str, set[str]], rules=LAYER_RULES) -> list[str]:
    """Every edge of ``graph`` (module -> imported modules) that a rule forbids."""
    out = []
    for mod, deps in sorted(graph.items()):
        for importer, forbidden, why in rules:
            if _under(mod, importer):
                out += [f"{mod} imports {d} ({why})" for d in sorted(deps) if any(_under(d, f) for f in forbidden)]
    return out


def private_imports(mods) -> list[str]:
    """``from X import _name`` where _name is another module's private name (or a private module
    of another subpackage)."""
    out = []
    for name, (path, is_pkg) in sorted(mods.items()):
        pkg = name if is_pkg else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.ImportFrom):
                continue
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not mod.startswith("rptc_pin"):
                continue
            for a in node.names:
                target = f"{mod}.{a.name}"
                if target in mods:  # a module: private only if it is another package's
                    if a.name.startswith("_") and mod != pkg:
                        out.append(f"{name} imports the private module {target}")
                elif a.name.startswith("_") and not a.name.startswith("__"):
                    out.append(f"{name} imports the private name {a.name} of {mod}")
            parts = mod.split(".")
            for i, p in enumerate(parts[1:], 1):  # a private module of another subpackage on the path
                if p.startswith("_") and not _under(pkg, ".".join(parts[:i])):
                    out.append(f"{name} imports from the private module {mod}")
                    break
    return out


def _graph():
    mods = _modules()
    return mods, {m: _imports(m, f, p, mods) for m, (f, p) in mods.items()}


def test_the_layer_checker_finds_a_violation():
    bad = {
        "rptc_pin.controllers.x": {"rptc_pin.plant.pinocchio", "rptc_pin.sim.log"},
        "rptc_pin.plant.y": {"rptc_pin.controllers.x"},
    }
    found = layer_violations(bad)
    assert len(found) == 1 and found[0].startswith("rptc_pin.controllers.x imports rptc_pin.plant.pinocchio")
    assert layer_violations({"rptc_pin.analysis.m": {"rptc_pin.plant.effects"}})
    assert layer_violations({"rptc_pin.analysis.m": {"rptc_pin.sim.log"}}) == []


def test_the_private_name_checker_finds_one(tmp_path):
    pkg = tmp_path / "rptc_pin"
    (pkg / "a").mkdir(parents=True)
    (pkg / "b").mkdir()
    (pkg / "a" / "x.py").write_text("_secret = 1\npublic = 2\n")
    (pkg / "a" / "_helpers.py").write_text("public = 3\n")
    (pkg / "a" / "y.py").write_text("from .x import public\nfrom ._helpers import public as p2\n")
    (pkg / "b" / "z.py").write_text("from ..a.x import _secret\nfrom ..a._helpers import public\n")
    mods = {}
    for f in pkg.rglob("*.py"):
        parts = list(f.relative_to(tmp_path).with_suffix("").parts)
        mods[".".join(parts)] = (f, False)
    for d in ("rptc_pin", "rptc_pin.a", "rptc_pin.b"):
        mods[d] = (tmp_path / "empty.py", True)
    (tmp_path / "empty.py").write_text("")
    found = private_imports(mods)
    assert found == [
        "rptc_pin.b.z imports the private name _secret of rptc_pin.a.x",
        "rptc_pin.b.z imports from the private module rptc_pin.a._helpers",
    ], found


def test_the_package_keeps_its_layers():
    mods, graph = _graph()
    assert len(graph) > 40
    assert layer_violations(graph) == []


def test_no_module_imports_another_modules_private_names():
    assert private_imports(_modules()) == []
