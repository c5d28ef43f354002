"""rptc_pin.util.jit: whether numba's on-disk cache already holds a kernel (the first-run notice)."""

from __future__ import annotations

import importlib
import sys

from rptc_pin.util.jit import cache_is_cold

KERNEL = """
from numba import njit


@njit(cache=True)
def plus_one(x):
    return x + 1.0
"""


def test_cache_is_cold_until_the_kernel_is_compiled_once(tmp_path, monkeypatch):
    """A cached kernel of a module never compiled here is cold; after its first call (which
    writes numba's index beside the module) it is not; something that is not a cached
    dispatcher gives no notice."""
    (tmp_path / "cold_module_for_test.py").write_text(KERNEL)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("cold_module_for_test", None)
    mod = importlib.import_module("cold_module_for_test")
    assert cache_is_cold(mod.plus_one)
    assert mod.plus_one(1.0) == 2.0
    assert not cache_is_cold(mod.plus_one)
    assert not cache_is_cold(len)
