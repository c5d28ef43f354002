"""What ``rptc-pin run`` says about its result folder: the fallback to ``NAME-2``, the files an
older result left behind (removed by ``--force``), and the final line naming every file written."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

from ..errors import FolderInUseError, ResultError
from .outdir import LOCK_FILE, locked

__all__ = ["RESULT_PATTERNS", "claim_out_dir", "clear_previous_result", "default_out_note", "files_line"]

#: The files a run writes into its folder (and so the ones an older result may have left there).
RESULT_PATTERNS = ("metrics.json", "report.md", "*.npz", "*.png", "playback.html")


@contextlib.contextmanager
def claim_out_dir(
    name: str, out: str | Path | None, *, force: bool = False, root: Path = Path("results")
) -> Iterator[Path]:
    """The run's result folder, locked for the ``with`` (:func:`rptc_pin.runner.prepare_out_dir`
    chooses it): with no ``out``, a default folder another process is using right now counts as
    taken too, and the next ``NAME-k`` is tried, so two runs started together never collide."""
    from .runner import prepare_out_dir

    taken: set[Path] = set()
    while True:
        path = prepare_out_dir(name, out, force=force, root=root, skip=taken)
        try:
            with locked(path):
                yield path
            return
        except FolderInUseError:
            if out is not None or path in taken:
                raise
            taken.add(path)


def default_out_note(name: str, out_arg: str | Path | None, out: Path) -> str | None:
    """The notice when the default folder ``results/NAME`` was taken and ``out`` is another one."""
    if out_arg is not None or out.name == name:
        return None
    return (f"results/{name} already holds results (or is in use): writing to {out} instead "
            "(--out DIR chooses the folder, --force with --out reuses one)")  # fmt: skip


def clear_previous_result(out: Path) -> list[Path]:
    """Remove the files of an older result from ``out`` (the :data:`RESULT_PATTERNS` only; anything
    else is left alone), so that a forced rerun leaves no old log or figure beside its new
    metrics.json; returns what was removed."""
    removed = []
    for pattern in RESULT_PATTERNS:
        for path in sorted(out.glob(pattern)):
            if path.is_file() and not path.is_symlink():
                try:
                    path.unlink()
                except OSError as exc:
                    raise ResultError(f"cannot remove the older result's '{path}': {exc.strerror or exc}") from None
                removed.append(path)
    return removed


def files_line(out: Path) -> str:
    """``results in DIR/: a, b, …``: every file the run left in its folder, by name."""
    names = sorted(
        p.name for p in Path(out).iterdir() if p.is_file() and p.name != LOCK_FILE and not p.name.startswith(".")
    )
    return f"results in {out}/: " + ", ".join(names)
