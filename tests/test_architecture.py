"""docs/architecture.md names every module of rptc_pin (issue 12: the data flow reads off the docs too)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_module_is_named_in_the_architecture_doc():
    doc = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    pkg = ROOT / "rptc_pin"
    modules = sorted(p.relative_to(pkg).as_posix() for p in pkg.rglob("*.py"))
    assert len(modules) > 40  # the package is where this test thinks it is
    missing = [m for m in modules if f"| `{m}` |" not in doc]
    assert not missing, f"docs/architecture.md has no row for: {', '.join(missing)}"
