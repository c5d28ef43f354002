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
HEAVY = ("numba", "rptc_pin.simulate", "rptc_pin._simulate", "rptc_pin._integrate", "rptc_pin.batch",
         "rptc_pin.runner", "rptc_pin._sweep.sweep", "rptc_pin._sweep.worker")  # fmt: skip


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
