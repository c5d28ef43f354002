"""The base of compiled laws: a law declares its records and one numba row kernel, the base
derives the rest (the contract, for users too: ``docs/kernel-laws.md``).

A :class:`KernelLaw` subclass declares

* ``kernel``: ONE ``@njit(cache=True)`` function, the law at one state and one sample::

      kernel(t, q, v, ref, nominal, p, s, out, log) -> float

  t [s]; q, v (n,) read-only [rad], [rad/s]; ref (3, n) read-only, the rows q_d, q̇_d, q̈_d;
  ``nominal`` the declared nominal term at q (below); ``p`` the parameter record (read-only by
  contract); ``s`` the run's state record (the kernel advances it); ``out`` (n,) what the law
  computes (the torque [N·m], or the acceleration [rad/s²] handed to the RNEA); ``log`` the
  logged internals of this sample, their columns side by side. Returns 0.0, or a nonzero code
  when the law cannot be evaluated (:meth:`KernelLaw.describe_failure` words it);
* :meth:`KernelLaw.kernel_params`: the parameter record, a structured numpy array of one element
  (:func:`record`: named fields, no slot numbers);
* :meth:`KernelLaw.initial_state`: the per-run state record before the first sample;
* ``logged``: the internals, ``(name, width)`` pairs (width an int, or ``"n"`` for the DOF),
  written side by side into ``log``;
* ``nominal``: the nominal term the base computes BEFORE the kernel, at the row's q:
  ``"none"`` (a (0,) array), ``"gravity"`` (ĝ(q), (n,) [N·m]) or ``"mass"`` (M̂(q), (n, n)
  [kg·m²], upper triangle at least; compiled by :mod:`rptc_pin.model.rbd` when it handles the
  model, Pinocchio's ``crba`` otherwise);
* ``torque_by_rnea``: True when ``out`` is an acceleration a and the torque is
  ``rnea(q, q̇, a)`` of the nominal model (M̂a + Ĉq̇ + ĝ), computed by the base AFTER the kernel;
* ``adds_torque`` (with ``torque_by_rnea``): ``out`` is then (2, n), out[0] the acceleration
  a and out[1] a torque [N·m] the base adds to the RNEA's (a switching term, …);
* ``friction``: the law's own friction estimate (:mod:`._friction`) or None; the base adds
  its τ̂_f(q̇) = b̂q̇ + F̂_c tanh(q̇/v_b) to the torque last.

From these the base derives :meth:`compute_torque` (a batch of one at one sample),
:meth:`compiled_law` for any number of states (the same kernel and the same Pinocchio algorithm
for every B, so a batch equals its single runs to the bit), ``has_batched_law`` and the override
guard (a subclass that overrides ``compute_torque`` gets no compiled law), the buffer checks,
and failure reporting (a row whose kernel returns nonzero becomes that state's
:class:`~rptc_pin.errors.DivergenceError`).

The loop over the rows is generated once per kernel (:func:`_rows_loop`) and compiled with
numba's cache: its cache key holds the kernel's module, name and source, so that editing a
kernel recompiles its loop.
"""

from __future__ import annotations

import hashlib
import inspect
import types
from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin
from numba import carray, njit
from numba import types as nbtypes
from numba.extending import intrinsic

from ..errors import DivergenceError
from ..model import rbd
from ..sim.log import batch_buffer
from ..util.jit import BufferTable, entry_point, f64_view, table_int
from ._kernels import friction_compensation
from .base import CompiledLaw, Controller, ControllerContext, Params, Reference, SampledReference, StateViews

__all__ = ["NOMINAL_TERMS", "KernelLaw", "record"]

#: The nominal terms a kernel law may ask the base for (``KernelLaw.nominal``).
NOMINAL_TERMS = ("none", "gravity", "mass")


def record(**fields: float | np.ndarray) -> np.ndarray:
    """A structured array of one element whose fields are the keyword arguments, in order:
    a scalar becomes a float64 field, an array a float64 field of its shape (values copied).

    >>> p = record(kp=np.ones(2), t_last=math.nan)  # p[0].kp, p[0].t_last in a kernel
    """
    values = {k: np.asarray(v, dtype=np.float64) for k, v in fields.items()}
    dtype = np.dtype([(k, np.float64, v.shape) for k, v in values.items()])
    out = np.zeros(1, dtype=dtype)
    for k, v in values.items():
        out[k][0] = v
    return out


class KernelLaw(Controller):
    """A controller whose law is one compiled row kernel (module docstring). Subclasses set
    ``name``, ``Params``, ``kernel``, ``logged``, ``nominal``, ``torque_by_rnea``, implement
    :meth:`kernel_params` and :meth:`initial_state`, and call ``super().__init__`` first."""

    kernel: ClassVar[Any]
    logged: ClassVar[tuple[tuple[str, int | str], ...]] = ()
    nominal: ClassVar[str] = "none"
    torque_by_rnea: ClassVar[bool] = False
    adds_torque: ClassVar[bool] = False

    def __init__(self, context: ControllerContext, params: Params) -> None:
        super().__init__(context, params)
        if self.nominal not in NOMINAL_TERMS:
            raise TypeError(f"{type(self).__name__}.nominal must be one of {NOMINAL_TERMS}, got {self.nominal!r}")
        self.model = context.nominal
        self.friction = None  # the law's friction estimate (FrictionEstimate), set by the subclass
        self._state: np.ndarray | None = None  # the state record of compute_torque's run
        self._one: _Bound | None = None  # compute_torque's batch of one
        self._last: dict[str, np.ndarray] = {}

    # --- what a law declares ---------------------------------------------------------------

    def kernel_params(self) -> np.ndarray:
        """The parameter record the kernel reads as ``p`` (a :func:`record`)."""
        raise NotImplementedError(f"{type(self).__name__} must define kernel_params()")

    def initial_state(self) -> np.ndarray:
        """The state record ``s`` of a run before its first sample (a :func:`record`)."""
        return record()

    def describe_failure(self, code: float, logged: Mapping[str, np.ndarray], state: Any) -> str:
        """The message of a state whose kernel returned ``code`` ≠ 0 (``logged``: that sample's
        internals, ``state``: its state record as the kernel left it, fields by name)."""
        return f"{self.name}: the law could not be evaluated (code {code:g})"

    # --- what the base derives -------------------------------------------------------------

    def reset(self) -> None:
        """Forget the run's state: the next :meth:`compute_torque` starts a new run."""
        fresh = self.initial_state()
        if self._state is None or self._state.dtype != fresh.dtype:
            self._state, self._one = fresh, None
        else:
            self._state[:] = fresh

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """The kernel at one state, (n,) [N·m]: a batch of one at one sample, on the run's state.

        Raises:
            DivergenceError: the kernel returned a nonzero code.
        """
        if self._state is None:
            self.reset()
        n = self.n
        if self._one is None:
            views = StateViews(np.zeros((1, n)), np.zeros((1, n)), np.zeros(1, dtype=np.int64))
            reference = SampledReference(np.zeros(1), np.zeros((1, n)), np.zeros((1, n)), np.zeros((1, n)))
            self._one = _Bound(self, reference, views, self._state)
        one = self._one
        one.times[0] = one.t[0] = float(t)
        one.R[0, 0], one.R[0, 1], one.R[0, 2] = ref.q, ref.v, ref.a
        one.Q[0], one.V[0] = q, v
        if one.step(0, 1):
            raise one.failure(0)
        self._last = {name: x[0, 0].copy() for name, x in one.internals.items()}
        return one.torque[0].copy()

    def internals(self) -> dict[str, np.ndarray]:
        """The logged internals of the last :meth:`compute_torque`, name → (width,) (copies)."""
        return {name: x.copy() for name, x in self._last.items()}

    @classmethod
    def has_batched_law(cls) -> bool:
        """True unless the class overrides :meth:`compute_torque` (then it has no compiled law)."""
        return cls.compute_torque is KernelLaw.compute_torque

    def compiled_law(self, reference: SampledReference, state: StateViews) -> CompiledLaw | None:
        """The kernel bound to ``reference`` and to the B states of ``state``; None for a
        subclass that overrides :meth:`compute_torque`.

        Raises:
            ValueError: ``state.q`` or ``state.v`` is not a (B, n) float64 array, or
                ``state.rows`` not a (B,) int64 one.
        """
        if not type(self).has_batched_law():
            return None
        bound = _Bound(self, reference, state, _tile(self.initial_state(), state.q.shape[0]))
        return CompiledLaw(step=bound.step, torque=bound.torque, failure=bound.failure, internals=bound.internals)


def _tile(rec: np.ndarray, B: int) -> np.ndarray:
    """B copies of a one-element record, (B,)."""
    return np.repeat(rec, B)


class _Bound:
    """A kernel law bound to a sampled reference and B states: the buffers, the compiled loop
    over the rows and the Pinocchio calls around it, chosen once (``step``)."""

    def __init__(self, law: KernelLaw, reference: SampledReference, state: StateViews, S: np.ndarray) -> None:
        n, who = law.n, law.name
        Q, V, rows = state.q, state.v, state.rows
        B = Q.shape[0] if isinstance(Q, np.ndarray) and Q.ndim == 2 else -1
        for key, x in (("q", Q), ("v", V)):
            if not (isinstance(x, np.ndarray) and x.dtype == np.float64 and x.shape == (B, n)):
                raise ValueError(f"{who} compiled law: state.{key} must be a (B, {n}) float64 array")
        if not (isinstance(rows, np.ndarray) and rows.dtype == np.int64 and rows.shape == (B,)):
            raise ValueError(f"{who} compiled law: state.rows must be a ({B},) int64 array")
        self.law, self.Q, self.V, self.rows = law, Q, V, rows
        self.times = [float(x) for x in reference.t]  # [s], a list: cheaper to index than an array
        T = len(self.times)
        self.R = np.ascontiguousarray(np.stack([reference.q, reference.v, reference.a], axis=1), dtype=np.float64)
        widths = [(name, n if w == "n" else int(w)) for name, w in law.logged]
        self.width = sum(w for _, w in widths)
        self.L = batch_buffer(B, T, self.width + 1)  # the internals, then the kernel's code
        self.internals: dict[str, np.ndarray] = {}
        col = 0
        for name, w in widths:
            self.internals[name] = self.L[..., col : col + w]
            col += w
        self.P, self.S = law.kernel_params(), S
        model = law.model
        threads = max(int(state.num_threads), 1)
        pool = pin.ModelPool(model, threads) if B > 1 else None
        data = model.createData()

        # the nominal term before the kernel, into NOM (B, …)
        before: Callable[[int], None] | None = None
        if law.nominal == "gravity":
            if B == 1:
                NOM = data.g[np.newaxis, :]  # computeGeneralizedGravity writes the data's own g
                grav, q0 = pin.computeGeneralizedGravity, Q[0]

                def before(m: int) -> None:
                    grav(model, data, q0)

            else:
                NOM, Z = np.empty((B, n)), np.zeros((B, n))
                par = pin.rneaInParallel

                def before(m: int) -> None:
                    par(threads, pool, Q[:m].T, Z[:m].T, Z[:m].T, NOM[:m].T)  # ĝ = rnea(q, 0, 0)

        elif law.nominal == "mass":
            NOM = np.zeros((B, n, n))
            rb = rbd.compile_model(model)
            if rb is not None:
                Zs = np.zeros((n, rbd.LOCAL_COLUMNS))
                mass = entry_point(_mass_rows, 1, Q, rb.ints, rb.reals, Zs, NOM)
                ints, reals = rb.ints, rb.reals

                def before(m: int) -> None:
                    mass(m, Q, ints, reals, Zs, NOM)

            else:
                crba = pin.crba

                def before(m: int) -> None:
                    for b in range(m):
                        np.copyto(NOM[b], crba(model, data, Q[b]))

        else:
            NOM = np.zeros((B, 0))

        # the kernel's output, and the torque after it
        self.torque = np.empty((B, n))  # [N·m]
        U = self.torque
        adds = law.torque_by_rnea and law.adds_torque
        OUT = np.empty((B, 2, n) if adds else (B, n)) if law.torque_by_rnea else U
        A = OUT[:, 0] if adds else OUT  # the RNEA's accelerations, (B, n)
        ADD = OUT if adds else np.zeros((1, 2, n))
        fr = law.friction
        F = np.ones((3, n)) if fr is None else np.stack([fr.viscous, fr.coulomb, fr.velocity_band]).astype(np.float64)
        finish = adds or fr is not None  # something to add to the torque
        after: Callable[[int], None] | None = None
        if law.torque_by_rnea:
            if B == 1:
                rnea, q0, v0, a0 = pin.rnea, Q[0], V[0], A[0]
                TAU = data.tau[np.newaxis, :]  # rnea writes the data's own tau
                if not finish:  # the torque is rnea's output buffer
                    self.torque = TAU

                    def after(m: int) -> None:
                        rnea(model, data, q0, v0, a0)

                else:
                    add = entry_point(_finish, 1, V, TAU, ADD, adds, F, fr is not None, U)
                    has_f = fr is not None

                    def after(m: int) -> None:
                        rnea(model, data, q0, v0, a0)
                        add(1, V, TAU, ADD, adds, F, has_f, U)

            else:
                par = pin.rneaInParallel
                add = entry_point(_finish, 1, V, U, ADD, adds, F, fr is not None, U) if finish else None
                has_f = fr is not None

                def after(m: int) -> None:
                    par(threads, pool, Q[:m].T, V[:m].T, A[:m].T, U[:m].T)  # M̂a + Ĉq̇ + ĝ
                    if add is not None:
                        add(m, V, U, ADD, adds, F, has_f, U)

        elif fr is not None:
            add = entry_point(_finish, 1, V, U, ADD, False, F, True, U)

            def after(m: int) -> None:
                add(m, V, U, ADD, False, F, True, U)

        times, R, P, L = self.times, self.R, self.P, self.L
        self.NOM = NOM
        self.t = np.array(self.times)  # [s], the one-state loop's copy
        one = [Q[0], V[0], R, NOM[0], OUT[0], P, S, L[0], self.t] if B == 1 else []
        if one and all(x.flags.c_contiguous and x.flags.aligned for x in one):
            # one state: the loop takes its buffers from one integer; the table owns them (and data)
            self.table = BufferTable(one, (n, T, self.width), owner=data)
            one_loop = entry_point(_one_loop(type(law).kernel, P, S, NOM.ndim - 1, OUT.ndim - 1), 0, 0)
            table = self.table

            def run(k: int, m: int) -> int:
                return one_loop(k, table.address)

        else:
            loop = entry_point(_rows_loop(type(law).kernel), 0, 1, 0.0, R, Q, V, NOM, P, S, rows, OUT, L)

            def run(k: int, m: int) -> int:
                return loop(k, m, times[k], R, Q, V, NOM, P, S, rows, OUT, L)

        # one closure per combination (a Python call costs about as much as a small kernel)
        if before is None and after is None:
            self.step = run
        elif before is None:

            def step(k: int, m: int) -> int:
                failed = run(k, m)
                after(m)
                return failed

            self.step = step
        elif after is None:

            def step(k: int, m: int) -> int:
                before(m)
                return run(k, m)

            self.step = step
        else:

            def step(k: int, m: int) -> int:
                before(m)
                failed = run(k, m)
                after(m)
                return failed

            self.step = step

    def failure(self, i: int) -> DivergenceError | None:
        """The error of running row i after a step that returned > 0, None if row i is fine."""
        r = int(self.rows[i])
        written = np.flatnonzero(~np.isnan(self.L[r, :, self.width]))  # the row's samples so far
        if written.size == 0:
            return None
        k = int(written[-1])  # its last: the sample of the step that failed
        code = float(self.L[r, k, self.width])
        if code == 0.0:
            return None
        logged = {name: x[r, k].copy() for name, x in self.internals.items()}
        return DivergenceError(self.law.describe_failure(code, logged, self.S.view(np.recarray)[r]))


# --- the compiled pieces the base owns -----------------------------------------------------------


def _loop_factory(_law: str):  # noqa: ANN202 - the template of every kernel's loop over the rows
    def rows_loop(k, m, tk, R, Q, V, NOM, P, S, rows, OUT, L):
        _law  # noqa: B018 - the kernel's identity (module, name, source): part of numba's cache key
        w = L.shape[2] - 1
        p = P[0]
        failed = 0
        for b in range(m):
            r = rows[b]
            code = _kernel(tk, Q[b], V[b], R[k], NOM[b], p, S[r], OUT[b], L[r, k, :w])  # noqa: F821 - a global
            L[r, k, w] = code
            if code != 0.0:
                failed += 1
        return failed

    return rows_loop


def _one_factory(_law: str):  # noqa: ANN202 - the template of every kernel's one-state loop
    def one_loop(k, tab):
        _law  # noqa: B018 - the kernel's identity and records: part of numba's cache key
        n, T, w = table_int(tab, _SLOTS), table_int(tab, _SLOTS + 1), table_int(tab, _SLOTS + 2)
        L = f64_view(tab, 7, (T, w + 1))
        P = carray(_void_pointer(table_int(tab, 5)), (1,), _P_DTYPE)  # noqa: F821 - a global
        S = carray(_void_pointer(table_int(tab, 6)), (1,), _S_DTYPE)  # noqa: F821 - a global
        code = _kernel(  # noqa: F821 - a global
            f64_view(tab, 8, T)[k], f64_view(tab, 0, n), f64_view(tab, 1, n), f64_view(tab, 2, (T, 3, n))[k],
            _nominal(tab, n), P[0], S[0], _out(tab, n), L[k, :w],  # noqa: F821 - globals
        )  # fmt: skip
        L[k, w] = code
        return 0 if code == 0.0 else 1

    return one_loop


_LOOPS: dict[Any, Any] = {}


def _generated(factory: Any, kernel: Any, extra: str = "", **globs: Any) -> Any:
    """``factory``'s loop with ``kernel`` (and ``globs``) as its globals, compiled with numba's
    cache (one per kernel, records and process).

    The closure's one cell, the kernel's module, name and source hash (and ``extra``: the
    records' layouts), keys numba's on-disk cache: the cache hashes a closure's cells, not its
    globals."""
    key = (factory, kernel, extra)
    if key not in _LOOPS:
        py = kernel.py_func
        source = inspect.getsource(py)
        tag = f"{py.__module__}.{py.__qualname__}:{hashlib.sha256(source.encode()).hexdigest()}:{extra}"
        proto = factory(tag)
        g = {"_kernel": kernel, "table_int": table_int, "f64_view": f64_view, "carray": carray,
             "_void_pointer": _void_pointer, "_SLOTS": _SLOTS, **globs}  # fmt: skip
        fn = types.FunctionType(proto.__code__, g, proto.__name__, None, proto.__closure__)
        fn.__module__, fn.__qualname__ = proto.__module__, proto.__qualname__
        _LOOPS[key] = njit(cache=True)(fn)
    return _LOOPS[key]


def _rows_loop(kernel: Any) -> Any:
    """The compiled loop of ``kernel`` over the running rows of a batch."""
    return _generated(_loop_factory, kernel)


#: the buffers of the one-state table: q, v, R, nominal, out, P, S, L, t, then n, T, width
_SLOTS = 9


def _one_loop(kernel: Any, P: np.ndarray, S: np.ndarray, nominal_ndim: int, out_ndim: int) -> Any:
    """The compiled one-state loop of ``kernel``: it takes its buffers from ONE integer, the
    address of a :class:`~rptc_pin.util.jit.BufferTable` (one array argument costs about as
    much as a small kernel)."""
    extra = f"{P.dtype.descr}|{S.dtype.descr}|{nominal_ndim}|{out_ndim}"
    views = (_view0, _view1, _view2)
    return _generated(
        _one_factory, kernel, extra, _P_DTYPE=P.dtype, _S_DTYPE=S.dtype,
        _nominal=views[nominal_ndim], _out=(_out1, _out2)[out_ndim - 1],
    )  # fmt: skip


@intrinsic
def _void_pointer(typingctx, address):
    """The integer ``address`` as a void pointer (no check: see :class:`BufferTable`)."""
    sig = nbtypes.voidptr(nbtypes.int64)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(nbtypes.voidptr))

    return sig, codegen


@njit(cache=True, inline="always")
def _view0(tab, n):
    return f64_view(tab, 3, 0)


@njit(cache=True, inline="always")
def _view1(tab, n):
    return f64_view(tab, 3, n)


@njit(cache=True, inline="always")
def _view2(tab, n):
    return f64_view(tab, 3, (n, n))


@njit(cache=True, inline="always")
def _out1(tab, n):
    return f64_view(tab, 4, n)


@njit(cache=True, inline="always")
def _out2(tab, n):
    return f64_view(tab, 4, (2, n))


@njit(cache=True)
def _mass_rows(m, Q, ints, reals, Z, M) -> None:
    """M̂(q) of the running rows b < m into M[b] (n, n), compiled CRBA (:func:`rbd.crba_local`)."""
    for b in range(m):
        rbd.crba_local(Q[b], ints, reals, Z, M[b])


@njit(cache=True)
def _finish(m, V, TAU, ADD, adds, F, friction, U) -> None:
    """U[b] = TAU[b] (+ ADD[b, 1] if ``adds``) (+ b̂q̇ + F̂_c tanh(q̇/v_b) if ``friction``) for the
    running rows b < m, (n,) [N·m]; F = [b̂ | F̂_c | v_b] (3, n)."""
    n = V.shape[1]
    for b in range(m):
        for i in range(n):
            x = TAU[b, i]
            if adds:
                x = x + ADD[b, 1, i]
            if friction:
                x = x + friction_compensation(V[b, i], F[0, i], F[1, i], F[2, i])
            U[b, i] = x
