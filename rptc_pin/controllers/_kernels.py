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
    (n, n + 2) scratch. Householder tridiagonalisation, then implicit QL with Wilkinson shifts
    (Numerical Recipes' tred2/tqli, eigenvalues only); A is not modified. Accurate to a few
    ulps of ‖A‖, as LAPACK's eigvalsh; NaN if the iteration does not converge."""
    n = A.shape[0]
    a = W[:, :n]
    d = W[:, n]
    e = W[:, n + 1]
    for i in range(n):
        for j in range(n):
            a[i, j] = A[i, j] if i <= j else A[j, i]
    # tred2 (eigenvalues only): reduce a to tridiagonal form, diagonal d, off-diagonal e
    for i in range(n - 1, 0, -1):
        m = i - 1
        h = 0.0
        if m > 0:
            scale = 0.0
            for k in range(m + 1):
                scale += abs(a[i, k])
            if scale == 0.0:
                e[i] = a[i, m]
            else:
                for k in range(m + 1):
                    a[i, k] /= scale
                    h += a[i, k] * a[i, k]
                f = a[i, m]
                g = -math.sqrt(h) if f >= 0.0 else math.sqrt(h)
                e[i] = scale * g
                h -= f * g
                a[i, m] = f - g
                f = 0.0
                for j in range(m + 1):
                    g = 0.0
                    for k in range(j + 1):
                        g += a[j, k] * a[i, k]
                    for k in range(j + 1, m + 1):
                        g += a[k, j] * a[i, k]
                    e[j] = g / h
                    f += e[j] * a[i, j]
                hh = f / (h + h)
                for j in range(m + 1):
                    f = a[i, j]
                    g = e[j] - hh * f
                    e[j] = g
                    for k in range(j + 1):
                        a[j, k] -= f * e[k] + g * a[i, k]
        else:
            e[i] = a[i, m]
        d[i] = h
    for i in range(n):
        d[i] = a[i, i]
    # tqli: implicit QL on (d, e)
    for i in range(1, n):
        e[i - 1] = e[i]
    if n > 0:
        e[n - 1] = 0.0
    for l_ in range(n):
        it = 0
        while True:
            m = l_
            while m < n - 1:
                dd = abs(d[m]) + abs(d[m + 1])
                if abs(e[m]) <= 2.220446049250313e-16 * dd:
                    break
                m += 1
            if m == l_:
                break
            it += 1
            if it > 60:
                return math.nan
            g = (d[l_ + 1] - d[l_]) / (2.0 * e[l_])
            r = math.hypot(g, 1.0)
            g = d[m] - d[l_] + e[l_] / (g + (r if g >= 0.0 else -r))
            s = 1.0
            c = 1.0
            p = 0.0
            i = m - 1
            early = False
            while i >= l_:
                f = s * e[i]
                b = c * e[i]
                r = math.hypot(f, g)
                e[i + 1] = r
                if r == 0.0:
                    d[i + 1] -= p
                    e[m] = 0.0
                    early = True
                    break
                s = f / r
                c = g / r
                g = d[i + 1] - p
                r = (d[i] - g) * s + 2.0 * c * b
                p = s * r
                d[i + 1] = g + p
                g = c * r - b
                i -= 1
            if early:
                continue
            d[l_] -= p
            e[l_] = g
            e[m] = 0.0
    lo = math.inf
    for i in range(n):
        if d[i] < lo:
            lo = d[i]
    return lo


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
