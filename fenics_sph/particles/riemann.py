r"""Exact solution of the Riemann problem of an ideal gas (for the shock-tube checks).

The classical solver (Toro, *Riemann Solvers and Numerical Methods for Fluid Dynamics*,
ch. 4): Newton iteration on the star-region pressure, then sampling of the self-similar
solution at ``xi = (x - x0)/t``. Used by the Sod shock-tube test of the SPH subsystem.
"""

from __future__ import annotations

import numpy as np

__all__ = ["exact_riemann"]


def _f(p, rho, pk, ck, gamma):
    """Toro's pressure function f_K and its derivative."""
    if p > pk:  # shock
        A = 2.0 / ((gamma + 1.0) * rho)
        B = (gamma - 1.0) / (gamma + 1.0) * pk
        s = np.sqrt(A / (p + B))
        return (p - pk) * s, s * (1.0 - 0.5 * (p - pk) / (B + p))
    # rarefaction
    r = (p / pk) ** ((gamma - 1.0) / (2.0 * gamma))
    return (2.0 * ck / (gamma - 1.0) * (r - 1.0),
            (p / pk) ** (-(gamma + 1.0) / (2.0 * gamma)) / (rho * ck))


def _star(left, right, gamma, tol=1e-14):
    rl, ul, pl = left
    rr, ur, pr = right
    cl, cr = np.sqrt(gamma * pl / rl), np.sqrt(gamma * pr / rr)
    p = max(tol, 0.5 * (pl + pr))
    for _ in range(100):
        fl, dl = _f(p, rl, pl, cl, gamma)
        fr, dr = _f(p, rr, pr, cr, gamma)
        dp = (fl + fr + ur - ul) / (dl + dr)
        pn = max(tol, p - dp)
        if abs(pn - p) < tol * 0.5 * (pn + p):
            p = pn
            break
        p = pn
    fl, _ = _f(p, rl, pl, cl, gamma)
    fr, _ = _f(p, rr, pr, cr, gamma)
    return p, 0.5 * (ul + ur) + 0.5 * (fr - fl)


def exact_riemann(x, t, left=(1.0, 0.0, 1.0), right=(0.125, 0.0, 0.1), gamma=1.4, x0=0.0):
    """Density, velocity and pressure of the exact ideal-gas Riemann solution.

    Args:
        x: positions, m (array).
        t: time, s (> 0).
        left, right: ``(rho, u, p)`` of the two initial states (kg/m^3, m/s, Pa);
            default Sod's problem.
        gamma: ratio of specific heats (> 1).
        x0: position of the initial discontinuity, m.

    Returns:
        ``(rho, u, p)`` arrays at ``x``.
    """
    x = np.asarray(x, dtype=float)
    rl, ul, pl = map(float, left)
    rr, ur, pr = map(float, right)
    g = float(gamma)
    cl, cr = np.sqrt(g * pl / rl), np.sqrt(g * pr / rr)
    ps, us = _star((rl, ul, pl), (rr, ur, pr), g)
    xi = (x - x0) / float(t)
    rho = np.empty_like(xi)
    u = np.empty_like(xi)
    p = np.empty_like(xi)
    gm = (g - 1.0) / (g + 1.0)
    for side in ("L", "R"):
        if side == "L":
            rk, uk, pk, ck, sgn = rl, ul, pl, cl, -1.0
            sel = xi < us
        else:
            rk, uk, pk, ck, sgn = rr, ur, pr, cr, 1.0
            sel = xi >= us
        xs = xi[sel]
        r_, u_, p_ = np.empty_like(xs), np.empty_like(xs), np.empty_like(xs)
        if ps > pk:  # shock
            rs = rk * (ps / pk + gm) / (gm * ps / pk + 1.0)
            S = uk + sgn * ck * np.sqrt((g + 1.0) / (2.0 * g) * ps / pk + (g - 1.0) / (2.0 * g))
            ahead = sgn * (xs - S) > 0.0
            r_[:] = np.where(ahead, rk, rs)
            u_[:] = np.where(ahead, uk, us)
            p_[:] = np.where(ahead, pk, ps)
        else:  # rarefaction
            rs = rk * (ps / pk) ** (1.0 / g)
            cs = ck * (ps / pk) ** ((g - 1.0) / (2.0 * g))
            head = uk + sgn * ck
            tail = us + sgn * cs
            ahead = sgn * (xs - head) > 0.0
            star = sgn * (xs - tail) < 0.0
            fan = ~ahead & ~star
            r_[ahead], u_[ahead], p_[ahead] = rk, uk, pk
            r_[star], u_[star], p_[star] = rs, us, ps
            xf = xs[fan]
            uf = 2.0 / (g + 1.0) * (-sgn * ck + (g - 1.0) / 2.0 * uk + xf)
            cf = -sgn * (uf - xf)
            rf = rk * (cf / ck) ** (2.0 / (g - 1.0))
            r_[fan], u_[fan], p_[fan] = rf, uf, pk * (cf / ck) ** (2.0 * g / (g - 1.0))
        rho[sel], u[sel], p[sel] = r_, u_, p_
    return rho, u, p
