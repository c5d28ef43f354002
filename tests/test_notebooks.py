"""The notebooks under ``notebooks/`` run from top to bottom as a user runs them, and are stored stripped.

Every ``notebooks/*.ipynb`` is picked up (a new notebook needs no change here):

* ``test_notebook_executes`` (slow) runs it with nbclient on the ``python3`` kernel, in the
  notebooks folder (so relative paths such as ``../configs`` resolve as they do in Jupyter),
  in the environment of a user's Jupyter: without ``RPTC_HEADLESS`` (so a cell that waited for
  a browser would hang the test until its timeout) and without ``MPLBACKEND`` (the kernel picks
  its inline backend), even when this process has them set (a probe cell appended in memory
  checks what the kernel ran with). Any cell error fails the test with the cell's traceback;
  the wall time of each notebook is printed (``pytest -s``);
* ``test_notebook_is_stripped`` checks that the file in the repository holds no outputs and no
  execution counts (in Jupyter: Edit → Clear Outputs of All Cells, then save), so diffs show
  the code and nothing else.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import nbformat
import pytest

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
CELL_TIMEOUT = 300  # [s] per cell
KERNEL = "python3"
NOT_IN_KERNEL_ENV = ("RPTC_HEADLESS", "MPLBACKEND")  # a user's Jupyter has neither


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
        if cell.cell_type == "code" and (cell.get("outputs") or cell.get("execution_count") is not None)
    ]
    assert not dirty, f"{path.name}: cells {dirty} hold outputs or execution counts; clear them"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_notebook_executes(path: Path):
    from nbclient import NotebookClient

    kernel_env = {k: v for k, v in os.environ.items() if k not in NOT_IN_KERNEL_ENV}
    nb = nbformat.read(path, as_version=4)
    # in memory only: what the kernel ran with (ipykernel sets its inline backend itself)
    env_probe = "import os, matplotlib; print(os.environ.get('RPTC_HEADLESS'), matplotlib.get_backend())"
    nb.cells.append(nbformat.v4.new_code_cell(env_probe))
    client = NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name=KERNEL,
        allow_errors=False,
        resources={"metadata": {"path": str(NOTEBOOK_DIR)}},  # the kernel's working directory
    )
    t0 = time.perf_counter()
    client.execute(env=kernel_env)  # raises CellExecutionError (with the traceback) on the first failing cell
    wall = time.perf_counter() - t0
    errors = [
        out
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.get("outputs", [])
        if out.get("output_type") == "error"
    ]
    assert not errors, f"{path.name}: {errors[0].get('ename')}: {errors[0].get('evalue')}"
    ran_with = nb.cells[-1].outputs[0]["text"].split()
    assert ran_with[0] == "None" and "inline" in ran_with[1], f"the kernel ran with {ran_with}"  # no Agg
    print(f"{path.name}: executed in {wall:.1f} s")
