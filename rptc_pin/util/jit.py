"""Calling compiled (numba) kernels from a hot loop without the dispatcher's per-call cost.

Two tools, both for kernels called once or a few times per sample:

* :func:`entry_point`: the compiled function of a kernel for fixed argument types, called
  without the dispatcher's type resolution;
* :class:`BufferTable`: the buffers a kernel works on, passed as ONE integer (the address of a
  table of their addresses) instead of one array argument each. Unboxing an array argument costs
  about as much as a small kernel's work (docs/performance.md); a kernel of a single run then
  takes its buffers from the table (:func:`f64_view`, :func:`i64_view`).

Both skip every check numba would make: the caller guarantees the types by construction.

numba's on-disk cache keys a kernel on its own source file only: a kernel that inlines
:func:`f64_view` (or any helper of another module) is not recompiled when that helper changes;
delete the ``*.nbi``/``*.nbc`` files under ``rptc_pin/`` after changing one.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numba import carray, njit, types
from numba.extending import intrinsic

__all__ = ["BufferTable", "cache_is_cold", "entry_point", "f64_view", "i64_view", "table_int"]


def cache_is_cold(*kernels: Any) -> bool:
    """Whether numba's on-disk cache has no index yet for one of the ``@njit(cache=True)``
    dispatchers ``kernels``: their first use in this installation compiles them (seconds, not
    microseconds), which a caller can say before it starts. False when it cannot tell."""
    try:
        return any(not os.path.exists(k._cache._cache_file._index_path) for k in kernels)
    except AttributeError:  # not a cached dispatcher, or numba's layout changed: no notice
        return False


def entry_point(kernel: Any, *args: Any) -> Any:
    """The compiled function of the numba dispatcher ``kernel`` for the types of ``args``.
     Calling a dispatcher resolves the numba type of every argument at every call, a cost per
    array argument comparable to a small kernel's work (docs/performance.md). The entry point is
    the function the dispatcher itself ends up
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


class BufferTable:
    """The addresses of a fixed set of buffers, and of a few integers, in one int64 array whose
    own address (:attr:`address`) a kernel takes as its only buffer argument.

    Slot i holds the address of ``buffers[i]`` (a C-contiguous, aligned float64 or int64 array, or
    a structured array of float64 fields, checked here), then come the integers ``ints`` (e.g.
    n, T). A kernel reads slot i back as an array with :func:`f64_view` / :func:`i64_view` (of the
    shape it knows) and the integers with :func:`table_int`.

    The table keeps references to its buffers, so they live as long as it does; whoever calls
    the kernel keeps the table. A buffer must not be reallocated while the table is in use (numpy
    arrays never are; a Pinocchio ``Data``'s vectors keep their memory for the data's life, and the
    table then holds the data too: pass it as ``owner``).

    Raises:
        ValueError: a buffer is not a C-contiguous, aligned float64 or int64 array.
    """

    def __init__(self, buffers: list[np.ndarray], ints: tuple[int, ...] = (), owner: Any = None) -> None:
        for i, x in enumerate(buffers):
            if not (
                isinstance(x, np.ndarray)
                and (x.dtype in (np.float64, np.int64) or _float_record(x.dtype))
                and x.flags.c_contiguous
                and x.flags.aligned
            ):
                raise ValueError(
                    f"buffer table: slot {i} must be a C-contiguous, aligned float64, int64 or float64-record array"
                )
        self.buffers, self.owner = list(buffers), owner
        self.table = np.array([x.ctypes.data for x in buffers] + [int(i) for i in ints], dtype=np.int64)
        self.address = int(self.table.ctypes.data)


def _float_record(dtype: np.dtype) -> bool:
    """Whether ``dtype`` is a structured dtype of float64 fields (scalars or subarrays)."""
    return dtype.names is not None and all(dtype[name].base == np.float64 for name in dtype.names)


@intrinsic
def _f64_pointer(typingctx, address):
    """The integer ``address`` as a float64 pointer (no check: see :class:`BufferTable`)."""
    sig = types.CPointer(types.float64)(types.int64)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.float64)))

    return sig, codegen


@intrinsic
def _i64_pointer(typingctx, address):
    """The integer ``address`` as an int64 pointer (no check: see :class:`BufferTable`)."""
    sig = types.CPointer(types.int64)(types.int64)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.int64)))

    return sig, codegen


@njit(cache=True, inline="always")
def table_int(table, i):
    """Slot i of the :class:`BufferTable` at address ``table``, as an integer."""
    return carray(_i64_pointer(table), (i + 1,))[i]


@njit(cache=True, inline="always")
def f64_view(table, i, shape):
    """The float64 buffer of slot i of the :class:`BufferTable` at address ``table``, as a
    C-ordered array of ``shape`` (an int or a tuple; the caller knows it)."""
    return carray(_f64_pointer(table_int(table, i)), shape)


@njit(cache=True, inline="always")
def i64_view(table, i, shape):
    """The int64 buffer of slot i of the :class:`BufferTable` at address ``table``."""
    return carray(_i64_pointer(table_int(table, i)), shape)
