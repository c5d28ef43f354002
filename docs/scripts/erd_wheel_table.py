"""Regenerate the example-robot-data table of docs/urdf-loading.md: every URDF of the installed
wheel loaded as ``rptc-pin info URDF`` loads it (default locks), then, for those refused, again
with ``--repair-inertia``.

Run: ``python docs/scripts/erd_wheel_table.py`` (about a minute); it prints the Markdown table
and one line per URDF (verdict, notices, or the refusal) below it.
"""

from __future__ import annotations

import re
import sys
import warnings
from importlib import metadata
from pathlib import Path

from rptc_pin.errors import RobotLoadError, RobotLoadWarning
from rptc_pin.model.robot import load_robot


def _wheel_robots() -> Path:
    dist = metadata.distribution("example-robot-data")
    for f in dist.files or ():
        parts = Path(str(f)).parts
        if "example-robot-data" in parts and "robots" in parts:
            p = Path(str(dist.locate_file(f))).resolve()
            while p.name != "robots":
                p = p.parent
            return p
    raise SystemExit("example-robot-data ships no robots/ folder")


def _kind(notice: str) -> str:
    """A notice in a few words, for the table."""
    for pattern, words in (
        (r"limbs hang", "base fixed, several limbs"),
        (r"made fixed", "floating base fixed"),
        (r"welded to the base", "welded link's inertia ignored"),
        (r"repaired to the nearest physical inertia", "slight inertia repaired"),
        (r"inertia dropped", "massless link's inertia dropped"),
        (r"nearly singular", "M(q) nearly singular"),
        (r"no effort limit", "no effort limit"),
        (r"same inertial", "identical placeholder inertials"),
        (r"larger than any mass inside", "inertia impossible for the geometry"),
        (r"vendor extensions", "vendor extension with dynamics ignored"),
    ):
        if re.search(pattern, notice):
            return words
    return notice.split(": ", 1)[-1][:60]


def _load(path: Path, **kwargs) -> tuple[list[str], str | None]:
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always", RobotLoadWarning)
        try:
            load_robot(path, **kwargs)
            error = None
        except RobotLoadError as exc:
            error = str(exc).split(": ", 1)[-1]
    return [str(w.message) for w in rec if issubclass(w.category, RobotLoadWarning)], error


def main() -> int:
    root = _wheel_robots()
    version = metadata.version("example-robot-data")
    rows: dict[str, list[str]] = {"no notice": [], "notices": [], "with --repair-inertia": [], "refused": []}
    why: dict[str, set[str]] = {k: set() for k in rows}
    lines = []
    for path in sorted(root.rglob("*.urdf")):
        rel = str(path.relative_to(root))
        notices, error = _load(path)
        if error is None:
            key = "notices" if notices else "no notice"
            kinds = sorted({_kind(n) for n in notices})
        else:
            notices2, error2 = _load(path, repair_inertia=True)
            key = "with --repair-inertia" if error2 is None else "refused"
            kinds = sorted({_kind(n) for n in notices2}) if error2 is None else [error2[:110]]
        rows[key].append(path.stem)
        why[key].update(kinds)
        lines.append(f"{key:>22}  {rel}: {'; '.join(kinds) or '-'}")
    print(f"## The example-robot-data wheel ({version}), as loaded by `rptc-pin info URDF`\n")
    print(f"All {sum(map(len, rows.values()))} URDFs of the wheel's `robots/` (default locks):\n")
    print("| verdict | URDFs | notices or reasons |")
    print("|---|---|---|")
    for key, names in rows.items():
        if names:
            print(f"| {key} ({len(names)}) | {', '.join(names)} | {'; '.join(sorted(why[key])) or '–'} |")
    print()
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
