"""The compiled pieces the RPTC laws share (:mod:`.rptc`, :mod:`.rptc_acc`): eqs. (3), (21),
(23), (33) and the guard of exp(·) in (23).

Numba, no fast-math: IEEE arithmetic in the written order, so that every law calling these
gets the same bits as the scalar formulas in its docstring.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["EXP_LIMIT", "REACH_LIMIT", "reaching_term", "sign", "sliding_variable", "smooth_sign"]

#: Largest exponent accepted in exp(·) of eq. (23): exp(709.78) is the largest finite double.
EXP_LIMIT = 700.0
#: Largest reaching torque (or acceleration) exp(·)/((r−1)Tc) of eq. (23), times M0 where the law
#: has it, treated as a number rather than an overflow: far beyond any actuator, and beyond what
#: an RK4 step can integrate.
REACH_LIMIT = 1e9


@njit(cache=True)
def sign(x: float) -> float:
    """sign(x) of eq. (3): −1, 0 or 1 (NaN stays NaN), as numpy.sign."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x


@njit(cache=True)
def smooth_sign(x: float, half_kappa: float, hard: bool) -> float:
    """Sgn(x) as the law uses it: sign (3) if ``hard``, else the smoothed sign (33),
    (e^{κx} − 1)/(e^{κx} + 1) = tanh(κx/2), with ``half_kappa`` = κ/2."""
    return sign(x) if hard else math.tanh(half_kappa * x)


@njit(cache=True)
def sliding_variable(e: float, ed: float, lam: float, alpha: float) -> tuple[float, float]:
    """One joint of eq. (21): χ_i = ė_i + λ_i Sig^α(e_i), Sig^α(e) = |e|^α sign(e); returns
    (χ_i, |e_i|^(α−1)), the second for the λα|e_i|^(α−1)ė_i term of (23)."""
    abs_e = abs(e)
    pow_e = abs_e ** (alpha - 1.0)  # |e_i|^(α−1)
    return ed + lam * (pow_e * abs_e * sign(e)), pow_e


@njit(cache=True)
def reaching_term(s: float, r: float, Tc: float) -> tuple[float, float]:
    """The exponent S^(r−1) of eq. (23) and the reaching term exp(S^(r−1))/((r−1)Tc).

    The exponent is checked before exp(·) is taken: beyond :data:`EXP_LIMIT` (or NaN) the term
    is returned as +inf, so that a law's ``term > REACH_LIMIT`` test rejects both cases and
    reports the exponent.
    """
    expo = s ** (r - 1.0)
    if not expo <= EXP_LIMIT:  # also catches NaN
        return expo, math.inf
    return expo, math.exp(expo) / ((r - 1.0) * Tc)
