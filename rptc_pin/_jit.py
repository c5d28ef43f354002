"""Calling compiled (numba) kernels from a hot loop without the dispatcher's per-call cost."""

from __future__ import annotations

from typing import Any

__all__ = ["entry_point"]


def entry_point(kernel: Any, *args: Any) -> Any:
    """The compiled function of the numba dispatcher ``kernel`` for the types of ``args``.

    Calling a dispatcher resolves the numba type of every argument at every call, ≈ 0.15 µs per
    array argument (measured: a 4-argument kernel costs 0.30 µs through its dispatcher and 0.17 µs
    through this entry point). The entry point is the function the dispatcher itself ends up
    calling; it is compiled here (or loaded from numba's cache) before any hot loop runs.

    It does NOT check its arguments: an array of another dtype, dimension or layout than the
    matching one in ``args`` is read as if it had that type (silently wrong numbers). Use it only
    with arguments whose types the caller guarantees by construction: buffers it allocated, rows
    of them, and the fresh float64 vectors ``pinocchio.aba``/``rnea`` return.

    Args:
        kernel: an ``@njit`` dispatcher.
        *args: example arguments, of exactly the types the loop will pass.
    """
    return kernel.compile(tuple(kernel.typeof_pyval(a) for a in args))
