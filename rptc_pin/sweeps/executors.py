"""Where a sweep's chunks run: serially here, in a local process pool, or on a Dask cluster.

:func:`execute` takes any :class:`concurrent.futures.Executor` (``None``: serially in this
process) and hands the records of each chunk to a callback as the chunk completes. The default
process pool (:func:`start_pool`) uses the forkserver start method (no fork of a parent with threads, e.g.
Dask's or tqdm's) and workers that cannot outlive the sweep
(:func:`~rptc_pin.sweeps.worker.init_pool_worker`); :func:`stop_pool` stops it at once.
:func:`dask_executor` connects to a Dask scheduler; every failure to reach it, or its loss
mid-sweep, is one :class:`~rptc_pin.errors.SimulationError` line.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import re
from collections.abc import Callable
from typing import Any

from ..errors import SimulationError
from .plan import SweepTask
from .worker import init_pool_worker, run_chunk, worker_ready

__all__ = ["dask_executor", "execute", "start_pool", "stop_pool"]


def _pool_context():
    """forkserver where available (no fork of a parent with threads, e.g. Dask's or tqdm's)."""
    methods = mp.get_all_start_methods()
    return mp.get_context("forkserver" if "forkserver" in methods else "spawn")


def start_pool(processes: int, controller: str, heap_bytes: int = 0) -> tuple[cf.ProcessPoolExecutor, list[cf.Future]]:
    """Start a pool of ``processes`` workers; returns it and one future per worker, which all
    complete once every worker has started (its kernels loaded, ``heap_bytes`` of memory for its
    chunks faulted in: see ``init_pool_worker`` and ``worker_ready``)."""
    ctx = _pool_context()
    pool = cf.ProcessPoolExecutor(
        max_workers=processes,
        mp_context=ctx,
        initializer=init_pool_worker,
        initargs=(controller, os.getpid(), int(heap_bytes), ctx.Barrier(processes)),
    )
    return pool, [pool.submit(worker_ready) for _ in range(processes)]


def stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Stop a process pool now: kill its workers (a chunk they were running is lost; every
    record of a completed chunk is already on disk) and wait for its manager thread, which then
    fails the chunks not started (BrokenProcessPool) and releases the queue's pipe.

    The workers ignore SIGTERM (see ``init_pool_worker``), so they are killed. ``shutdown(wait=
    False)`` alone lets them finish the chunks already queued to them and the interpreter wait
    for that at exit; cancelling the futures before the workers are gone makes Python 3.11's
    pool raise InvalidStateError in its thread; neither happens in this order."""
    kill = getattr(pool, "kill_workers", None)  # Python ≥ 3.14
    if kill is not None:
        kill()
    else:  # before 3.14 there is no public way to reach the workers
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            if proc.is_alive():
                proc.kill()
    pool.shutdown(wait=True)


def execute(
    chunks: list[list[SweepTask]],
    executor: cf.Executor | None,
    window: int,
    on_done: Callable[[list[dict[str, Any]]], None],
    *,
    fingerprint: str | None = None,
    cancel: bool = True,
) -> None:
    """Run chunks of tasks (serially when executor is None), calling on_done with the records of
    each chunk, in order, as the chunk completes; keeps at most ``window`` chunks in flight.
    Every chunk that completed is passed to on_done before a failure is re-raised; the chunks
    still in flight are then cancelled, unless ``cancel`` is False (the caller stops the executor
    itself)."""
    if executor is None:
        for c in chunks:
            on_done(run_chunk(c, fingerprint))
        return
    it = iter(chunks)
    pending: set[cf.Future] = set()

    def fill() -> None:
        while len(pending) < window:
            c = next(it, None)
            if c is None:
                return
            pending.add(executor.submit(run_chunk, c, fingerprint))

    fill()
    try:
        while pending:
            done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            error: BaseException | None = None
            for f in done:
                pending.discard(f)
                try:
                    recs = f.result()
                except BaseException as exc:  # noqa: BLE001 - re-raised below, after the others are saved
                    error = error or exc
                    continue
                on_done(recs)
            if error is not None:
                raise error
            fill()
    finally:
        if cancel:
            for f in pending:
                f.cancel()


_ADDRESS = re.compile(r"^(?:(tcp|tls|inproc|ucx|ws|wss)://)?(\[[0-9a-fA-F:]+\]|[^:/\[\]]+)(?::(\d{1,5}))?/?$")


def _check_address(address: str) -> None:
    m = _ADDRESS.match(address)
    if m is None or (m.group(3) is not None and not 0 < int(m.group(3)) < 65536):
        raise SimulationError(f"--scheduler {address!r} is not a Dask scheduler address (e.g. tcp://host:8786)")


def dask_executor(address: str, *, timeout: float = 10.0, quiet: bool = False):
    """A client of the Dask scheduler at ``address`` and its executor.

    With ``quiet``, Dask's and tornado's own log records (reconnection attempts, their
    tracebacks) are silenced: the caller reports a lost scheduler itself, in one line (the CLI does).

    Raises:
        SimulationError: Dask is not installed, the address is malformed, or nothing answers.
    """
    _check_address(address)
    try:
        import distributed
    except ImportError:
        raise SimulationError("--scheduler needs Dask's distributed: pip install rptc-pin[dask]") from None
    if quiet:
        import logging

        for name in ["distributed", "tornado", *logging.root.manager.loggerDict]:
            if name.split(".")[0] in ("distributed", "tornado"):
                logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    try:
        client = distributed.Client(address, timeout=f"{timeout:g}s")
    except Exception as exc:  # noqa: BLE001 - Dask raises OSError, TimeoutError, ValueError, ...
        msg = " ".join(str(exc).split()) or type(exc).__name__
        raise SimulationError(f"cannot connect to the Dask scheduler at {address}: {msg}") from None
    return client, client.get_executor()
