"""The notebooks under ``notebooks/`` run headless from top to bottom and are stored stripped.

Every ``notebooks/*.ipynb`` is picked up (a new notebook needs no change here):

* ``test_notebook_executes`` (slow) runs it with nbclient on the ``python3`` kernel, in the
  notebooks folder (so relative paths such as ``../configs`` resolve as they do in Jupyter), with
  ``RPTC_HEADLESS=1`` (nothing may block or open a browser) and ``MPLBACKEND=Agg``; any cell
  error fails the test with the cell's traceback;
* ``test_notebook_is_stripped`` checks that the file in the repository holds no outputs and no
  execution counts (in Jupyter: Edit → Clear Outputs of All Cells, then save), so diffs show
  the code and nothing else.
"""

from __future__ import annotations

import time
from pathlib import Path

import nbformat
import pytest

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
CELL_TIMEOUT = 300  # [s] per cell
KERNEL = "python3"


def _ids(paths: list[Path]) -> list[str]:
    return [p.name for p in paths]


def test_the_newcomer_notebooks_exist():
    names = {p.name for p in NOTEBOOKS}
    assert {"01_paper_2dof.ipynb", "02_any_urdf.ipynb"} <= names, sorted(names)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_notebook_is_stripped(path: Path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    dirty = [
        i
        for i, cell in enumerate(nb.cells)
        if cell.cell_type == "code"
        and (cell.get("outputs") or cell.get("execution_count") is not None)
    ]
    assert not dirty, f"{path.name}: cells {dirty} hold outputs or execution counts; clear them"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_notebook_executes(path: Path, monkeypatch):
    from nbclient import NotebookClient

    monkeypatch.setenv("RPTC_HEADLESS", "1")  # the kernel inherits this environment
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name=KERNEL,
        allow_errors=False,
        resources={"metadata": {"path": str(NOTEBOOK_DIR)}},  # the kernel's working directory
    )
    t0 = time.perf_counter()
    client.execute()  # raises CellExecutionError (with the traceback) on the first failing cell
    wall = time.perf_counter() - t0
    errors = [
        out
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.get("outputs", [])
        if out.get("output_type") == "error"
    ]
    assert not errors, f"{path.name}: {errors[0].get('ename')}: {errors[0].get('evalue')}"
    print(f"{path.name}: executed in {wall:.1f} s")
