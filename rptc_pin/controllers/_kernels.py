"""The compiled pieces the RPTC laws share (:mod:`.rptc`, :mod:`.rptc_acc`): eqs. (3), (21),
(23), (33) and the guard of exp(·) in (23).

Numba, no fast-math: IEEE arithmetic in the written order, so that every law calling these
gets the same bits as the scalar formulas in its docstring.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = [
    "EXP_LIMIT",
    "REACH_LIMIT",
    "friction_compensation",
    "min_eigenvalue",
    "power",
    "reaching_term",
    "sign",
    "sliding_variable",
    "smooth_sign",
]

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


@njit(cache=True)
def friction_compensation(v: float, viscous: float, coulomb: float, band: float) -> float:
    """One joint of a law's own friction estimate (:mod:`._friction`): b̂q̇ + F̂_c tanh(q̇/v_b) [N·m]."""
    return viscous * v + coulomb * math.tanh(v / band)


@njit(cache=True)
def min_eigenvalue(A, W) -> float:
    """The smallest eigenvalue of the symmetric matrix whose UPPER triangle is A (n, n); W is
    (n + 2, n) scratch, A is not modified.

    Householder tridiagonalisation T (Numerical Recipes' tred2, without its scaling against
    overflow: for entries far inside 1e±150, such as mass matrices), then the smallest root of
    det(T − xI) by Laguerre's method on the Sturm recurrence from Gershgorin's lower bound,
    which converges to that root from the left, monotonically and cubically (real roots only).
    Accurate to a few ulps of ‖A‖, as LAPACK's eigvalsh (the tests compare them).
    """
    n = A.shape[0]
    a = W[:n]
    d = W[n]
    e = W[n + 1]
    for i in range(n):
        for j in range(i, n):
            a[i, j] = a[j, i] = A[i, j]
    # tred2 (eigenvalues only): reduce a to tridiagonal form, diagonal d, off-diagonal e
    for i in range(n - 1, 0, -1):
        m = i - 1
        h = 0.0
        if m > 0:
            for k in range(m + 1):
                h += a[i, k] * a[i, k]
            f = a[i, m]
            if h == 0.0:
                e[i] = f
            else:
                g = -math.sqrt(h) if f >= 0.0 else math.sqrt(h)
                e[i] = g
                h -= f * g
                a[i, m] = f - g
                inv_h = 1.0 / h
                f = 0.0
                for j in range(m + 1):
                    g = 0.0
                    for k in range(j + 1):
                        g += a[j, k] * a[i, k]
                    for k in range(j + 1, m + 1):
                        g += a[k, j] * a[i, k]
                    e[j] = g * inv_h
                    f += e[j] * a[i, j]
                hh = f * (0.5 * inv_h)
                for j in range(m + 1):
                    f = a[i, j]
                    g = e[j] - hh * f
                    e[j] = g
                    for k in range(j + 1):
                        a[j, k] -= f * e[k] + g * a[i, k]
        else:
            e[i] = a[i, m]
    for i in range(n):
        d[i] = a[i, i]
    # the smallest root of p(x) = det(T − xI) by Laguerre's method from Gershgorin's lower
    # bound: for a polynomial with real roots it rises monotonically (cubically) to that root
    x = math.inf
    for i in range(n):
        r = abs(e[i]) if i > 0 else 0.0
        if i < n - 1:
            r += abs(e[i + 1])
        x = min(x, d[i] - r)
    for _ in range(100):
        p0, p1 = 1.0, d[0] - x  # p_{k−1}, p_k of the Sturm recurrence, and their derivatives in x
        dp0, dp1 = 0.0, -1.0
        ddp0, ddp1 = 0.0, 0.0
        for k in range(1, n):
            ee, dk = e[k] * e[k], d[k] - x
            p0, p1 = p1, dk * p1 - ee * p0
            dp0, dp1 = dp1, dk * dp1 - p0 - ee * dp0
            ddp0, ddp1 = ddp1, dk * ddp1 - 2.0 * dp0 - ee * ddp0
            if abs(p1) > 1e150:  # keep the recurrence finite (G, H below are ratios)
                p0, p1, dp0, dp1, ddp0, ddp1 = (1e-150 * p0, 1e-150 * p1, 1e-150 * dp0, 1e-150 * dp1,
                                                1e-150 * ddp0, 1e-150 * ddp1)  # fmt: skip
        if p1 == 0.0:
            return x
        G = dp1 / p1  # Σ 1/(x − λ_i) < 0 left of every root
        H = G * G - ddp1 / p1  # Σ 1/(x − λ_i)²
        root = math.sqrt(max((n - 1) * (n * H - G * G), 0.0))
        den = G - root if G < 0.0 else G + root
        if den == 0.0:
            return x
        x_new = x - n / den
        if not x_new > x:  # no more progress: converged to rounding
            return x
        if x_new - x <= 2.220446049250313e-16 * abs(x_new):
            return x_new
        x = x_new
    return x


@njit(cache=True)
def power(x: float, y: float) -> float:
    """x**y for x ≥ 0, with the exact cases y = 2 (x·x), ½ (√x), 1 (x) taken without pow(·)
    (numpy takes the same for ``array ** y``), which the laws' default exponents hit."""
    if y == 2.0:
        return x * x
    if y == 0.5:
        return math.sqrt(x)
    if y == 1.0:
        return x
    return x**y
