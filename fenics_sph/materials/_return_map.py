r"""Numba kernels of the elastic-plastic models: Hill48 / von Mises with mixed hardening.

Pure functions of arrays and scalars (no globals, closures or classes), ``cache=True``.
Every point writes only its own slot, so the loops are race-free ``prange`` loops; they run
in chunks of :data:`CHUNK` points so that the small scratch arrays are allocated once per
chunk, not once per point.

Conventions:

* stresses, backstresses and strain increments are Voigt 6-vectors in the order
  (xx, yy, zz, xy, yz, zx); stresses and backstresses hold tensor components;
* the elastic stiffness acts on *engineering* strains: ``dsigma = C_eng . (de_xx, de_yy,
  de_zz, 2 de_xy, 2 de_yz, 2 de_zx)``; it is orthotropic in the material frame, so it is
  stored as its normal 3x3 block ``cn`` (row-major, 9 values) and the shear moduli
  ``cs`` (3 values);
* the Hill48 matrix (theory.md section 6) is stored the same way: normal block ``an`` (9)
  and shear diagonal ``ash`` (3) = (2N, 2L, 2M)/(F+G+H);
* ``g = df/dsigma_voigt = 3/2 A xi / sigma_eq`` is the flow direction as the derivative
  with respect to the Voigt vector; the plastic strain increment (tensor components) is
  ``dlam * (g_n, g_s/2)`` and the stress it relaxes is ``dlam * C_eng . g``.

History columns of every point (``history`` of shape (n, k)):

    0..5    backstress alpha (Voigt tensor components), Pa: in the material frame when
            ``use_axes`` is 1, else in the global frame
    6       effective strain rate of the last step sqrt(2/3 D':D'), 1/s
    7       effective plastic strain increment of the last step
    8..16   material axes Q (row-major; the columns are the material a, b, c axes in
            global coordinates); only when ``use_axes`` is 1

References: thesis ch. 5.2 (Hill48, mixed hardening, Eq. 5.1-5.48), ch. 5.4 (DYNA3D
material 52/53 and its tangent-stiffness update), ch. 5.4.8 (EOS), 5.4.10 (spall).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from fenics_sph.materials._eos import eos_pressure, eos_sound_speed

#: points per chunk of the parallel loop (scratch arrays are allocated per chunk)
CHUNK = 512

# integer switches (kernel arguments, documented in the wrapper classes)
METHOD_RETURN_MAP = 0
METHOD_TANGENT_STIFFNESS = 1

RATE_NONE = 0
RATE_COWPER_SYMONDS = 1   # rate_params: (C [1/s], p)
RATE_JOHNSON_COOK = 2     # rate_params: (C, epsdot0 [1/s])
RATE_TABULATED = 3        # table rows: rate, sigma_y, H', E, eps_fail

SPALL_NONE = 0
SPALL_PRESSURE = 1        # spall_params: (p_cut [Pa, < 0],)
SPALL_PRINCIPAL = 2       # spall_params: (sigma_cut [Pa, > 0],)
SPALL_GRADY = 3           # spall_params: (c0 [m/s], Y [Pa], eps_c, K_c [Pa m^0.5])

STATUS_OK = 0
STATUS_NOT_CONVERGED = 1

H_ALPHA = 0
H_RATE = 6
H_DEPS = 7
H_AXES = 8
N_HISTORY = 8
N_HISTORY_AXES = 17

# hard (float64[8]) layout
K_SIGY, K_HP, K_BETA, K_K, K_E0, K_EPSF, K_B, K_N = 0, 1, 2, 3, 4, 5, 6, 7


# ------------------------------------------------------------------------------------------
# small linear algebra on 3x3 matrices and Voigt vectors (scratch arrays, no allocation)
# ------------------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def _cayley(w, dt, r):
    """Rotation ``r = (I - W dt/2)^-1 (I + W dt/2)`` of the spin ``w`` (Hughes-Winget)."""
    # axial vector of A = W dt / 2
    a1 = 0.5 * dt * w[2, 1]
    a2 = 0.5 * dt * w[0, 2]
    a3 = 0.5 * dt * w[1, 0]
    # A = [[0, -a3, a2], [a3, 0, -a1], [-a2, a1, 0]] for a skew w
    f = 2.0 / (1.0 + a1 * a1 + a2 * a2 + a3 * a3)
    # A^2 = a a^T - |a|^2 I
    aa = a1 * a1 + a2 * a2 + a3 * a3
    r[0, 0] = 1.0 + f * (a1 * a1 - aa)
    r[1, 1] = 1.0 + f * (a2 * a2 - aa)
    r[2, 2] = 1.0 + f * (a3 * a3 - aa)
    r[0, 1] = f * (-a3 + a1 * a2)
    r[1, 0] = f * (a3 + a1 * a2)
    r[0, 2] = f * (a2 + a1 * a3)
    r[2, 0] = f * (-a2 + a1 * a3)
    r[1, 2] = f * (-a1 + a2 * a3)
    r[2, 1] = f * (a1 + a2 * a3)


@njit(cache=True, inline="always")
def _rot_out(s, q):
    """In place ``s <- q s q^T`` of the Voigt tensor ``s`` (``q`` 3x3), unrolled."""
    t00, t11, t22, t01, t12, t02 = s[0], s[1], s[2], s[3], s[4], s[5]
    m00 = q[0, 0] * t00 + q[0, 1] * t01 + q[0, 2] * t02
    m01 = q[0, 0] * t01 + q[0, 1] * t11 + q[0, 2] * t12
    m02 = q[0, 0] * t02 + q[0, 1] * t12 + q[0, 2] * t22
    m10 = q[1, 0] * t00 + q[1, 1] * t01 + q[1, 2] * t02
    m11 = q[1, 0] * t01 + q[1, 1] * t11 + q[1, 2] * t12
    m12 = q[1, 0] * t02 + q[1, 1] * t12 + q[1, 2] * t22
    m20 = q[2, 0] * t00 + q[2, 1] * t01 + q[2, 2] * t02
    m21 = q[2, 0] * t01 + q[2, 1] * t11 + q[2, 2] * t12
    m22 = q[2, 0] * t02 + q[2, 1] * t12 + q[2, 2] * t22
    s[0] = m00 * q[0, 0] + m01 * q[0, 1] + m02 * q[0, 2]
    s[1] = m10 * q[1, 0] + m11 * q[1, 1] + m12 * q[1, 2]
    s[2] = m20 * q[2, 0] + m21 * q[2, 1] + m22 * q[2, 2]
    s[3] = m00 * q[1, 0] + m01 * q[1, 1] + m02 * q[1, 2]
    s[4] = m10 * q[2, 0] + m11 * q[2, 1] + m12 * q[2, 2]
    s[5] = m00 * q[2, 0] + m01 * q[2, 1] + m02 * q[2, 2]


@njit(cache=True, inline="always")
def _rot_in(s, q):
    """In place ``s <- q^T s q`` of the Voigt tensor ``s`` (``q`` 3x3), unrolled."""
    t00, t11, t22, t01, t12, t02 = s[0], s[1], s[2], s[3], s[4], s[5]
    m00 = q[0, 0] * t00 + q[1, 0] * t01 + q[2, 0] * t02
    m01 = q[0, 0] * t01 + q[1, 0] * t11 + q[2, 0] * t12
    m02 = q[0, 0] * t02 + q[1, 0] * t12 + q[2, 0] * t22
    m10 = q[0, 1] * t00 + q[1, 1] * t01 + q[2, 1] * t02
    m11 = q[0, 1] * t01 + q[1, 1] * t11 + q[2, 1] * t12
    m12 = q[0, 1] * t02 + q[1, 1] * t12 + q[2, 1] * t22
    m20 = q[0, 2] * t00 + q[1, 2] * t01 + q[2, 2] * t02
    m21 = q[0, 2] * t01 + q[1, 2] * t11 + q[2, 2] * t12
    m22 = q[0, 2] * t02 + q[1, 2] * t12 + q[2, 2] * t22
    s[0] = m00 * q[0, 0] + m01 * q[1, 0] + m02 * q[2, 0]
    s[1] = m10 * q[0, 1] + m11 * q[1, 1] + m12 * q[2, 1]
    s[2] = m20 * q[0, 2] + m21 * q[1, 2] + m22 * q[2, 2]
    s[3] = m00 * q[0, 1] + m01 * q[1, 1] + m02 * q[2, 1]
    s[4] = m10 * q[0, 2] + m11 * q[1, 2] + m12 * q[2, 2]
    s[5] = m00 * q[0, 2] + m01 * q[1, 2] + m02 * q[2, 2]


@njit(cache=True, inline="always")
def _hill_q2(v, an, ash):
    """``3/2 v^T A v`` of a Voigt vector (the squared Hill equivalent stress).

    The mean normal stress is removed first (A annihilates it): ``v^T A v`` of a stress
    dominated by its pressure would otherwise lose the deviatoric part to round-off.
    """
    vm = (v[0] + v[1] + v[2]) / 3.0
    x0, x1, x2 = v[0] - vm, v[1] - vm, v[2] - vm
    qn = (x0 * (an[0] * x0 + an[1] * x1 + an[2] * x2)
          + x1 * (an[3] * x0 + an[4] * x1 + an[5] * x2)
          + x2 * (an[6] * x0 + an[7] * x1 + an[8] * x2))
    qs = ash[0] * v[3] * v[3] + ash[1] * v[4] * v[4] + ash[2] * v[5] * v[5]
    return 1.5 * (qn + qs)


@njit(cache=True, inline="always")
def _hill_grad(v, an, ash, q, g):
    """``g = 3/2 A v / q`` into ``g`` (6,)."""
    f = 1.5 / q
    g[0] = f * (an[0] * v[0] + an[1] * v[1] + an[2] * v[2])
    g[1] = f * (an[3] * v[0] + an[4] * v[1] + an[5] * v[2])
    g[2] = f * (an[6] * v[0] + an[7] * v[1] + an[8] * v[2])
    g[3] = f * ash[0] * v[3]
    g[4] = f * ash[1] * v[4]
    g[5] = f * ash[2] * v[5]


@njit(cache=True, inline="always")
def _stiff(cn, cs, sc, v, out):
    """``out = sc * C_eng . v`` (``v`` engineering Voigt)."""
    out[0] = sc * (cn[0] * v[0] + cn[1] * v[1] + cn[2] * v[2])
    out[1] = sc * (cn[3] * v[0] + cn[4] * v[1] + cn[5] * v[2])
    out[2] = sc * (cn[6] * v[0] + cn[7] * v[1] + cn[8] * v[2])
    out[3] = sc * cs[0] * v[3]
    out[4] = sc * cs[1] * v[4]
    out[5] = sc * cs[2] * v[5]


@njit(cache=True, inline="always")
def flow_stress(hard, rate_kind, rate_params, tab, lam, epsdot):
    r"""Surface radius ``R(lam, epsdot)`` and ``dR/dlam``; also the kinematic modulus.

    The uniaxial flow stress along the material x axis is

    .. math:: \sigma_x = (\sigma_y + \beta H' \varepsilon + B \varepsilon^n)\,\phi(\dot\varepsilon),
              \qquad \varepsilon = k\lambda,\quad R = k \sigma_x

    with ``k = R / sigma_y`` the theta = 0 factor of the Hill closed form (1 for von Mises)
    and ``phi`` the rate factor (Cowper-Symonds ``1 + (epsdot/C)^(1/p)``, Johnson-Cook
    ``1 + C ln max(epsdot/epsdot0, 1)``, or 1). A tabulated law replaces ``sigma_y`` and
    ``H'`` by their values interpolated at ``epsdot``.

    Returns:
        (R, dR/dlam, C_k) with the Prager modulus ``C_k = 2/3 (1 - beta) H'``, Pa.
    """
    sy = hard[K_SIGY]
    hp = hard[K_HP]
    beta = hard[K_BETA]
    k = hard[K_K]
    phi = 1.0
    if rate_kind == RATE_COWPER_SYMONDS:
        if epsdot > 0.0:
            phi = 1.0 + (epsdot / rate_params[0]) ** (1.0 / rate_params[1])
    elif rate_kind == RATE_JOHNSON_COOK:
        if epsdot > rate_params[1]:
            phi = 1.0 + rate_params[0] * np.log(epsdot / rate_params[1])
    elif rate_kind == RATE_TABULATED:
        sy = _interp(tab, 1, epsdot)
        hp = _interp(tab, 2, epsdot)
    eps = k * lam
    s = sy + beta * hp * eps
    ds = beta * hp
    if hard[K_B] != 0.0:
        ee = max(eps, 1e-12)
        s += hard[K_B] * ee ** hard[K_N]
        ds += hard[K_B] * hard[K_N] * ee ** (hard[K_N] - 1.0)
    return k * s * phi, k * k * ds * phi, 2.0 / 3.0 * (1.0 - beta) * hp


@njit(cache=True, parallel=True)
def flow_stresses(hard, rate_kind, rate_params, tab, lam, epsdot, out):
    """:func:`flow_stress` (the radius R only) of arrays ``lam``, ``epsdot`` into ``out``."""
    for i in prange(lam.shape[0]):
        R, _, _ = flow_stress(hard, rate_kind, rate_params, tab, lam[i], epsdot[i])
        out[i] = R


@njit(cache=True, inline="always")
def _interp(tab, row, x):
    """Linear interpolation of ``tab[row]`` against ``tab[0]``, clamped at the ends."""
    m = tab.shape[1]
    if x <= tab[0, 0]:
        return tab[row, 0]
    if x >= tab[0, m - 1]:
        return tab[row, m - 1]
    j = 0
    while tab[0, j + 1] < x:
        j += 1
    t = (x - tab[0, j]) / (tab[0, j + 1] - tab[0, j])
    return (1.0 - t) * tab[row, j] + t * tab[row, j + 1]


@njit(cache=True, inline="always")
def return_map_point(xi, an, ash, mn, ms, hard, rate_kind, rate_params, tab, lam_n, epsdot,
                     tol, max_iter, work):
    r"""Closest-point (backward Euler) return of a trial relative stress to the Hill surface.

    Solves for the plastic multiplier ``dlam`` of

    .. math:: \xi = \xi^{tr} - \Delta\lambda\, M g(\xi),\qquad
              \sigma_{eq}(\xi) = R(\lambda_n + \Delta\lambda),\qquad
              g = \tfrac32 A\xi/\sigma_{eq}

    with ``M = C_eng + (1 - beta) C_k diag(1, 1, 1, 1/2, 1/2, 1/2)`` (elastic relaxation
    plus Prager backstress). With ``gamma = 3/2 dlam / R`` the relative stress is
    ``xi(gamma) = (I + gamma M A)^-1 xi_tr``: a 3x3 solve for the normal block and three
    divisions for the shears, so the Newton iteration is on the single scalar ``dlam``
    (bracketed, with bisection as a safeguard).

    Args:
        xi: (6,) trial relative stress ``sigma_tr - alpha_n`` (material frame); overwritten
            with the returned relative stress.
        an, ash: Hill matrix blocks. mn: (9,) normal block of M; ms: (3,) shear diagonal.
        hard, rate_kind, rate_params, tab: hardening law (see :func:`flow_stress`).
        lam_n: accumulated plastic multiplier at the start of the step.
        epsdot: effective strain rate, 1/s.
        tol: relative tolerance on ``sigma_eq - R``.
        max_iter: Newton iterations allowed.
        work: (12,) scratch.

    Returns:
        (dlam, status, R) with status 0 when converged.
    """
    # MA (normal block) and shear factors
    ma = work  # first 9 entries
    for a in range(3):
        for b in range(3):
            ma[3 * a + b] = (mn[3 * a] * an[b] + mn[3 * a + 1] * an[3 + b]
                             + mn[3 * a + 2] * an[6 + b])
    mu3 = ms[0] * ash[0]
    mu4 = ms[1] * ash[1]
    mu5 = ms[2] * ash[2]
    t0, t1, t2, t3, t4, t5 = xi[0], xi[1], xi[2], xi[3], xi[4], xi[5]
    # (I + gam M A) leaves the hydrostatic part unchanged (A annihilates it): solve for the
    # deviatoric part only, which avoids cancellation when the pressure dwarfs R
    tm = (t0 + t1 + t2) / 3.0
    t0 -= tm
    t1 -= tm
    t2 -= tm
    R0, _, _ = flow_stress(hard, rate_kind, rate_params, tab, lam_n, epsdot)
    lo = 0.0
    hi = np.inf
    dlam = 0.0
    status = STATUS_NOT_CONVERGED
    R = R0
    x0 = t0
    x1 = t1
    x2 = t2
    y3 = t3
    y4 = t4
    y5 = t5
    res = np.inf
    dl_eval = 0.0
    for it in range(max_iter):
        dl_eval = dlam
        R, Rp, _ = flow_stress(hard, rate_kind, rate_params, tab, lam_n + dlam, epsdot)
        gam = 1.5 * dlam / R
        dgam = 1.5 / R - 1.5 * dlam * Rp / (R * R)
        # T = I + gam MA; inverse by the adjugate
        m00 = 1.0 + gam * ma[0]
        m01 = gam * ma[1]
        m02 = gam * ma[2]
        m10 = gam * ma[3]
        m11 = 1.0 + gam * ma[4]
        m12 = gam * ma[5]
        m20 = gam * ma[6]
        m21 = gam * ma[7]
        m22 = 1.0 + gam * ma[8]
        c00 = m11 * m22 - m12 * m21
        c01 = m02 * m21 - m01 * m22
        c02 = m01 * m12 - m02 * m11
        c10 = m12 * m20 - m10 * m22
        c11 = m00 * m22 - m02 * m20
        c12 = m02 * m10 - m00 * m12
        c20 = m10 * m21 - m11 * m20
        c21 = m01 * m20 - m00 * m21
        c22 = m00 * m11 - m01 * m10
        det = m00 * c00 + m01 * c10 + m02 * c20
        idet = 1.0 / det
        x0 = idet * (c00 * t0 + c01 * t1 + c02 * t2)
        x1 = idet * (c10 * t0 + c11 * t1 + c12 * t2)
        x2 = idet * (c20 * t0 + c21 * t1 + c22 * t2)
        # dx/dgam = -T^-1 MA x
        z0 = ma[0] * x0 + ma[1] * x1 + ma[2] * x2
        z1 = ma[3] * x0 + ma[4] * x1 + ma[5] * x2
        z2 = ma[6] * x0 + ma[7] * x1 + ma[8] * x2
        dx0 = -idet * (c00 * z0 + c01 * z1 + c02 * z2)
        dx1 = -idet * (c10 * z0 + c11 * z1 + c12 * z2)
        dx2 = -idet * (c20 * z0 + c21 * z1 + c22 * z2)
        y3 = t3 / (1.0 + gam * mu3)
        y4 = t4 / (1.0 + gam * mu4)
        y5 = t5 / (1.0 + gam * mu5)
        dy3 = -mu3 * y3 / (1.0 + gam * mu3)
        dy4 = -mu4 * y4 / (1.0 + gam * mu4)
        dy5 = -mu5 * y5 / (1.0 + gam * mu5)
        ax0 = an[0] * x0 + an[1] * x1 + an[2] * x2
        ax1 = an[3] * x0 + an[4] * x1 + an[5] * x2
        ax2 = an[6] * x0 + an[7] * x1 + an[8] * x2
        q2 = 1.5 * (x0 * ax0 + x1 * ax1 + x2 * ax2
                    + ash[0] * y3 * y3 + ash[1] * y4 * y4 + ash[2] * y5 * y5)
        q = np.sqrt(max(q2, 0.0))
        res = q - R
        if abs(res) <= tol * R:
            status = STATUS_OK
            break
        if q > 0.0:
            dq = 1.5 * (ax0 * dx0 + ax1 * dx1 + ax2 * dx2
                        + ash[0] * y3 * dy3 + ash[1] * y4 * dy4 + ash[2] * y5 * dy5) / q
        else:
            dq = 0.0
        # Newton on F = R/q - 1, which is linear in dlam for von Mises with linear
        # hardening (one step) and nearly linear for Hill48
        F = R / q - 1.0 if q > 0.0 else np.inf
        dF = (Rp * q - R * dq * dgam) / (q * q) if q > 0.0 else 0.0
        if F < 0.0:
            lo = dlam
        else:
            hi = dlam
        new = dlam - F / dF if dF > 0.0 else -1.0
        if not (lo < new < hi):
            if hi < np.inf:
                new = 0.5 * (lo + hi)
            else:
                new = 2.0 * lo + (res / R) * 1e-3 + 1e-30
        if abs(new - dlam) <= 1e-15 * abs(dlam) and it > 2:
            break      # stagnated at round-off: accepted below if close enough
        dlam = new
    # xi, R and res belong to the last evaluated dlam. Far beyond the surface (trial
    # sigma_eq ~ 1e4 R) the 3x3 solve limits the accuracy to ~1e-10 R: accept a stagnated
    # iteration with |f| <= 1e-9 R, then scale the deviator radially onto the surface
    # (a change of order |f|, which puts f at round-off)
    if status != STATUS_OK and abs(res) <= max(tol, 1e-9) * R:
        status = STATUS_OK
    fac = R / (res + R) if status == STATUS_OK else 1.0
    xi[0] = fac * x0 + tm
    xi[1] = fac * x1 + tm
    xi[2] = fac * x2 + tm
    xi[3] = fac * y3
    xi[4] = fac * y4
    xi[5] = fac * y5
    return dl_eval, status, R


# ------------------------------------------------------------------------------------------
# the update of arrays of points
# ------------------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def _principal_max(s):
    """Largest eigenvalue of the symmetric Voigt tensor ``s`` (trigonometric method)."""
    p1 = s[3] * s[3] + s[4] * s[4] + s[5] * s[5]
    m = (s[0] + s[1] + s[2]) / 3.0
    if p1 == 0.0:
        return max(s[0], max(s[1], s[2]))
    a0 = s[0] - m
    a1 = s[1] - m
    a2 = s[2] - m
    p2 = a0 * a0 + a1 * a1 + a2 * a2 + 2.0 * p1
    p = np.sqrt(p2 / 6.0)
    # det(B)/2, B = (S - m I)/p
    det = (a0 * (a1 * a2 - s[4] * s[4]) - s[3] * (s[3] * a2 - s[4] * s[5])
           + s[5] * (s[3] * s[4] - a1 * s[5]))
    r = det / (2.0 * p * p * p)
    r = min(1.0, max(-1.0, r))
    phi = np.arccos(r) / 3.0
    return m + 2.0 * p * np.cos(phi)


@njit(cache=True, parallel=True)
def elastoplastic_update(stress, rho, e, eps_p, history, failed, D, W, dt,
                         cn, cs, an, ash, hard, method, rate_kind, rate_params, tab,
                         eos_kind, eos_params, rho0, spall_kind, spall_params, wave,
                         use_axes, iso_el, plastic, tol, max_iter, c_out, dep_out, status):
    r"""Stress update of ``n`` points: rotation, elastic predictor, return map, EOS, spall.

    Per point, over the step ``dt``:

    1. objective rotation of stress and backstress with the Hughes-Winget rotation
       ``Rw = (I - W dt/2)^-1 (I + W dt/2)`` (an incrementally objective integration of the
       Jaumann rate); the material axes rotate with the same ``Rw``, ``Q <- Rw Q``;
    2. stress and ``D dt`` into the material frame ``Q^T (.) Q`` (the backstress is stored
       there);
    3. elastic predictor ``sigma_tr = sigma + C_eng . de`` (orthotropic ``C``);
    4. if ``f(sigma_tr - alpha) > tol R``: closest-point return
       (:func:`return_map_point`, ``method`` 0) or the thesis's tangent-stiffness update
       (``method`` 1, forward Euler with the elastic-plastic tangent of the start of the
       plastic part: drifts off the surface);
    5. with an EOS (``eos_kind >= 0``): the stress keeps only its deviator and the pressure
       comes from the EOS with the energy equation solved implicitly (exact for EOS linear
       in ``e``): ``e_new = e_n + dt/rho * sigma_mean : D``;
    6. spall and erosion: once ``failed`` the point carries no deviatoric stress and no
       tension (only a compressive pressure).

    Args:
        stress, rho, e, eps_p, history, failed: the state arrays (see ``MaterialState``);
            ``eps_p`` holds the accumulated plastic multiplier (effective plastic strain).
        D, W: (n, 3, 3) rate of deformation and spin, 1/s. dt: s.
        cn, cs: orthotropic stiffness blocks (material frame, Pa). an, ash: Hill matrix.
        hard: (8,) hardening data (see :func:`flow_stress`; [5] failure strain or inf).
        method: 0 return map, 1 tangent stiffness.
        rate_kind, rate_params, tab: rate dependence (tab (5, m): rate, sigma_y, H', E,
            eps_fail; only with RATE_TABULATED).
        eos_kind: -1 (no EOS) or an ``_eos`` kind; eos_params; rho0 reference density.
        spall_kind, spall_params: spall criterion.
        wave: (4,) [P-wave modulus, max shear modulus, bulk modulus (Pa), and the bound
            factor ``sqrt(3/2 lambda_max)`` of the Hill matrix in the Frobenius metric].
        use_axes: 1 if history[:, 8:17] holds per-point material axes.
        iso_el: 1 if the elastic stiffness is isotropic (the predictor then runs in the
            global frame, saving two rotations per elastic step).
        plastic: 0 for a purely elastic (orthotropic) material.
        tol: relative tolerance of the return map. max_iter: its iteration limit.
        c_out: (n,) wave speed, m/s (output).
        dep_out: (n, 6) plastic strain increment (global frame, tensor components) or a
            (0, 6) array to skip it.
        status: (n,) int8, 1 where the return map did not converge (the point is left
            unchanged then).
    """
    n = stress.shape[0]
    nchunk = (n + CHUNK - 1) // CHUNK
    want_dep = dep_out.shape[0] == n
    beta = hard[K_BETA]
    fast_iso = 1 if (iso_el == 1 and method == METHOD_RETURN_MAP) else 0
    for ic in prange(nchunk):
        sig = np.empty(6)
        alp = np.empty(6)
        de = np.empty(6)   # strain increment, tensor components
        dee = np.empty(6)  # engineering
        xi = np.empty(6)
        g = np.empty(6)
        tmp = np.empty(6)
        rw = np.empty((3, 3))
        q = np.empty((3, 3))
        qo = np.empty((3, 3))
        mn = np.empty(9)
        ms = np.empty(3)
        work = np.empty(12)
        for i in range(ic * CHUNK, min(n, (ic + 1) * CHUNK)):
            status[i] = STATUS_OK
            d = D[i]
            w = W[i]
            # 1. objective rotation (Hughes-Winget) and 2. the material frame
            _cayley(w, dt, rw)
            for k in range(6):
                sig[k] = stress[i, k]
                alp[k] = history[i, H_ALPHA + k]
            old0, old1, old2, old3, old4, old5 = sig[0], sig[1], sig[2], sig[3], sig[4], sig[5]
            de[0] = d[0, 0] * dt
            de[1] = d[1, 1] * dt
            de[2] = d[2, 2] * dt
            de[3] = 0.5 * (d[0, 1] + d[1, 0]) * dt
            de[4] = 0.5 * (d[1, 2] + d[2, 1]) * dt
            de[5] = 0.5 * (d[0, 2] + d[2, 0]) * dt
            trd = d[0, 0] + d[1, 1] + d[2, 2]
            dm0 = d[0, 0] - trd / 3.0
            dm1 = d[1, 1] - trd / 3.0
            dm2 = d[2, 2] - trd / 3.0
            d01 = 0.5 * (d[0, 1] + d[1, 0])
            d12 = 0.5 * (d[1, 2] + d[2, 1])
            d02 = 0.5 * (d[0, 2] + d[2, 0])
            epsdot = np.sqrt(2.0 / 3.0 * (dm0 * dm0 + dm1 * dm1 + dm2 * dm2
                                          + 2.0 * (d01 * d01 + d12 * d12 + d02 * d02)))
            if use_axes == 1:
                # Q_new = Rw Q_old, so the rotated stress seen in the new material frame,
                # Q_new^T (Rw sigma Rw^T) Q_new, is the old stress in the old frame; the
                # backstress is kept in the material frame and needs no rotation.
                for a in range(3):
                    for b in range(3):
                        qo[a, b] = history[i, H_AXES + 3 * a + b]
                for a in range(3):
                    for b in range(3):
                        q[a, b] = rw[a, 0] * qo[0, b] + rw[a, 1] * qo[1, b] + rw[a, 2] * qo[2, b]
                if fast_iso == 1:
                    # isotropic elasticity commutes with rotations: predict in the global
                    # frame and go to the material frame only for the yield check
                    _rot_out(sig, rw)
                    inframe = False
                else:
                    _rot_in(sig, qo)
                    _rot_in(de, q)
                    inframe = True
            else:
                _rot_out(sig, rw)
                if beta < 1.0:
                    _rot_out(alp, rw)
                inframe = True
            for k in range(3):
                dee[k] = de[k]
                dee[k + 3] = 2.0 * de[k + 3]
            sc = 1.0
            if rate_kind == RATE_TABULATED:
                sc = _interp(tab, 3, epsdot) / hard[K_E0]
            dlam = 0.0
            if failed[i] == 0:
                # 3. elastic predictor
                _stiff(cn, cs, sc, dee, tmp)
                for k in range(6):
                    sig[k] += tmp[k]
                if plastic == 1:
                    lam_n = eps_p[i]
                    R, Rp, ck = flow_stress(hard, rate_kind, rate_params, tab, lam_n, epsdot)
                    inside = False
                    if not inframe:
                        # rotation-invariant bound sigma_eq <= wave[3] (|dev sigma| + |alpha|)
                        # (Frobenius norms): points well inside skip the rotation
                        sm = (sig[0] + sig[1] + sig[2]) / 3.0
                        n2 = ((sig[0] - sm) ** 2 + (sig[1] - sm) ** 2 + (sig[2] - sm) ** 2
                              + 2.0 * (sig[3] * sig[3] + sig[4] * sig[4] + sig[5] * sig[5]))
                        a2 = (alp[0] * alp[0] + alp[1] * alp[1] + alp[2] * alp[2]
                              + 2.0 * (alp[3] * alp[3] + alp[4] * alp[4] + alp[5] * alp[5]))
                        inside = wave[3] * (np.sqrt(n2) + np.sqrt(a2)) < (1.0 - 1e-10) * R
                    qtr = 0.0
                    if not inside:
                        for k in range(6):
                            xi[k] = sig[k]
                        if not inframe:
                            _rot_in(xi, q)
                        for k in range(6):
                            xi[k] -= alp[k]
                        qtr = np.sqrt(max(_hill_q2(xi, an, ash), 0.0))
                    if not inside and qtr - R > tol * R:
                        if not inframe:
                            for k in range(6):
                                sig[k] = xi[k] + alp[k]
                            inframe = True
                        if method == METHOD_RETURN_MAP:
                            for k in range(9):
                                mn[k] = sc * cn[k]
                            mn[0] += ck
                            mn[4] += ck
                            mn[8] += ck
                            for k in range(3):
                                ms[k] = sc * cs[k] + 0.5 * ck
                            dlam, st, R = return_map_point(xi, an, ash, mn, ms, hard, rate_kind,
                                                           rate_params, tab, lam_n, epsdot,
                                                           tol, max_iter, work)
                            if st != STATUS_OK:
                                status[i] = st
                                continue
                            _hill_grad(xi, an, ash, R, g)
                            for k in range(3):
                                alp[k] += ck * dlam * g[k]
                                alp[k + 3] += ck * dlam * 0.5 * g[k + 3]
                            for k in range(6):
                                sig[k] = xi[k] + alp[k]
                        else:
                            dlam = _tangent_stiffness(sig, alp, xi, tmp, dee, g, an, ash, cn,
                                                      cs, sc, R, Rp, ck, work)
                        eps_p[i] = lam_n + dlam
            # back to the global frame
            if use_axes == 1 and inframe:
                _rot_out(sig, q)
            if want_dep:
                if dlam > 0.0:
                    _hill_grad(xi, an, ash, np.sqrt(max(_hill_q2(xi, an, ash), 1e-300)), g)
                    for k in range(3):
                        tmp[k] = dlam * g[k]
                        tmp[k + 3] = 0.5 * dlam * g[k + 3]
                    if use_axes == 1:
                        _rot_out(tmp, q)
                    for k in range(6):
                        dep_out[i, k] = tmp[k]
                else:
                    for k in range(6):
                        dep_out[i, k] = 0.0
            # erosion at the failure strain
            epsf = hard[K_EPSF]
            if rate_kind == RATE_TABULATED:
                epsf = _interp(tab, 4, epsdot)
            if failed[i] == 0 and eps_p[i] * hard[K_K] >= epsf:
                failed[i] = 1
                for k in range(6):
                    sig[k] = 0.0
            pw_old = (old0 * d[0, 0] + old1 * d[1, 1] + old2 * d[2, 2]
                      + old3 * (d[0, 1] + d[1, 0]) + old4 * (d[1, 2] + d[2, 1])
                      + old5 * (d[0, 2] + d[2, 0]))
            # 5. EOS: deviator from the return map, pressure from the EOS
            if eos_kind >= 0:
                m = (sig[0] + sig[1] + sig[2]) / 3.0
                sig[0] -= m
                sig[1] -= m
                sig[2] -= m
                if failed[i] == 1:
                    for k in range(6):
                        sig[k] = 0.0
                pw_dev = (sig[0] * d[0, 0] + sig[1] * d[1, 1] + sig[2] * d[2, 2]
                          + sig[3] * (d[0, 1] + d[1, 0]) + sig[4] * (d[1, 2] + d[2, 1])
                          + sig[5] * (d[0, 2] + d[2, 0]))
                estar = e[i] + 0.5 * dt * (pw_old + pw_dev) / rho[i]
                pa = eos_pressure(eos_kind, eos_params, rho0, rho[i], estar)
                pb = eos_pressure(eos_kind, eos_params, rho0, rho[i], estar + 1.0) - pa
                kk = 0.5 * dt * trd / rho[i]
                enew = estar - kk * pa / (1.0 + kk * pb)
                p = pa + pb * (enew - estar)
                if failed[i] == 1 and p < 0.0:
                    p = 0.0
                    enew = estar
                sig[0] -= p
                sig[1] -= p
                sig[2] -= p
                e[i] = enew
            else:
                if failed[i] == 1:
                    # no deviator, no tension: a compressive pressure from the bulk modulus
                    pold = -(old0 + old1 + old2) / 3.0
                    p = max(pold - wave[2] * trd * dt, 0.0)
                    for k in range(6):
                        sig[k] = 0.0
                    sig[0] = -p
                    sig[1] = -p
                    sig[2] = -p
                pw_new = (sig[0] * d[0, 0] + sig[1] * d[1, 1] + sig[2] * d[2, 2]
                          + sig[3] * (d[0, 1] + d[1, 0]) + sig[4] * (d[1, 2] + d[2, 1])
                          + sig[5] * (d[0, 2] + d[2, 0]))
                e[i] += 0.5 * dt * (pw_old + pw_new) / rho[i]
            # 6. spall
            if spall_kind != SPALL_NONE and failed[i] == 0:
                p = -(sig[0] + sig[1] + sig[2]) / 3.0
                spall = False
                if spall_kind == SPALL_PRESSURE:
                    spall = p < spall_params[0]
                elif spall_kind == SPALL_PRINCIPAL:
                    spall = _principal_max(sig) > spall_params[0]
                else:
                    c0 = spall_params[0]
                    ps = np.sqrt(2.0 * rho0 * c0 * c0 * spall_params[1] * spall_params[2])
                    if trd > 0.0:
                        pb_ = (3.0 * rho0 * c0 * spall_params[3] * spall_params[3] * trd) \
                            ** (1.0 / 3.0)
                        ps = min(ps, pb_)
                    spall = -p > ps
                if spall:
                    failed[i] = 1
                    for k in range(6):
                        sig[k] = 0.0
            for k in range(6):
                stress[i, k] = sig[k]
                history[i, H_ALPHA + k] = alp[k]
            history[i, H_RATE] = epsdot
            history[i, H_DEPS] = dlam
            if use_axes == 1:
                for a in range(3):
                    for b in range(3):
                        history[i, H_AXES + 3 * a + b] = q[a, b]
            # wave speed
            if eos_kind >= 0:
                ce = eos_sound_speed(eos_kind, eos_params, rho0, rho[i], e[i])
                c_out[i] = np.sqrt(ce * ce + 4.0 / 3.0 * sc * wave[1] / rho[i])
            else:
                c_out[i] = np.sqrt(sc * wave[0] / rho[i])


@njit(cache=True)
def _tangent_stiffness(sig, alp, xi, tmp, dee, g, an, ash, cn, cs, sc, R, Rp, ck, work):
    r"""The thesis's tangent-stiffness (forward Euler) update (DYNA3D material 33/52).

    ``sig`` holds the elastic trial ``sigma_n + C de``; ``tmp`` the elastic increment
    ``C de``. The elastic fraction ``r`` of the step is found exactly from
    ``f(sigma_n + r C de) = 0`` (a quadratic in ``r``); the rest of the increment is
    integrated with the elastic-plastic tangent evaluated once at the yield point,

    .. math:: \Delta\lambda = \frac{g\cdot C\,\Delta\varepsilon_{rest}}
              {g\cdot C g + (1-\beta) C_k (|g_n|^2 + \tfrac12 |g_s|^2) + R'},

    with no return to the surface, so the state drifts. Returns ``dlam``; ``xi`` ends as the
    relative stress used for the flow direction.
    """
    # xi_n = sigma_n - alpha_n, xi currently the trial relative stress
    for k in range(6):
        work[k] = sig[k] - tmp[k] - alp[k]   # xi_n
    a = _hill_q2(tmp, an, ash)
    # b = 2 * 3/2 xi_n^T A dsig
    for k in range(6):
        work[6 + k] = work[k] + tmp[k]
    qab = _hill_q2(work[6:12], an, ash)
    qa = _hill_q2(work[0:6], an, ash)
    b = qab - qa - a
    c = qa - R * R
    r = 0.0
    if c < 0.0 and a > 0.0:
        disc = b * b - 4.0 * a * c
        r = (-b + np.sqrt(max(disc, 0.0))) / (2.0 * a)
        r = min(max(r, 0.0), 1.0)
    for k in range(6):
        xi[k] = work[k] + r * tmp[k]
    qc = np.sqrt(max(_hill_q2(xi, an, ash), 1e-300))
    _hill_grad(xi, an, ash, qc, g)
    # rest of the strain increment
    for k in range(6):
        work[k] = (1.0 - r) * dee[k]
    _stiff(cn, cs, sc, work[0:6], work[6:12])
    num = 0.0
    for k in range(6):
        num += g[k] * work[6 + k]
    _stiff(cn, cs, sc, g, work[0:6])
    den = Rp + ck * (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]
                     + 0.5 * (g[3] * g[3] + g[4] * g[4] + g[5] * g[5]))
    for k in range(6):
        den += g[k] * work[k]
    dlam = num / den
    if dlam <= 0.0:
        return 0.0
    for k in range(6):
        sig[k] -= dlam * work[k]
    for k in range(3):
        alp[k] += ck * dlam * g[k]
        alp[k + 3] += ck * dlam * 0.5 * g[k + 3]
    return dlam


@njit(cache=True, parallel=True)
def hill_yield_function(stress, alpha_hist, eps_p, epsdot, an, ash, hard, rate_kind,
                        rate_params, tab, use_axes, out):
    """``f = sigma_eq(sigma - alpha) - R`` of every point into ``out`` (n,), Pa.

    ``alpha_hist`` is the history array (backstress in columns 0..5, axes in 8..16 when
    ``use_axes``, the backstress then in the material frame).
    """
    n = stress.shape[0]
    for i in prange(n):
        xi = np.empty(6)
        for k in range(6):
            xi[k] = stress[i, k] - alpha_hist[i, k]
        if use_axes == 1:
            q = np.empty((3, 3))
            for a in range(3):
                for b in range(3):
                    q[a, b] = alpha_hist[i, H_AXES + 3 * a + b]
            for k in range(6):
                xi[k] = stress[i, k]
            _rot_in(xi, q)
            for k in range(6):
                xi[k] -= alpha_hist[i, k]
        R, _, _ = flow_stress(hard, rate_kind, rate_params, tab, eps_p[i], epsdot[i])
        out[i] = np.sqrt(max(_hill_q2(xi, an, ash), 0.0)) - R


@njit(cache=True, parallel=True)
def von_mises_update(stress, rho, e, eps_p, history, D, W, dt, lam, mu, sigma_y, hp, beta,
                     c_out, dep_out):
    r"""Closed-form radial return of isotropic von Mises with linear mixed hardening.

    An independent implementation (no Hill matrix, no Newton iteration) used as the
    reference of the Hill48 kernel: with ``s_tr = dev(sigma_tr - alpha_n)`` and
    ``q_tr = sqrt(3/2 s_tr:s_tr)``,

    .. math:: \Delta\lambda = \frac{q_{tr} - R_n}{3\mu + H'},\quad
              \mathrm{dev}\,\sigma = \mathrm{dev}\,\sigma_{tr}
              - 3\mu\Delta\lambda\, s_{tr}/q_{tr},\quad
              \Delta\alpha = \tfrac23 (1-\beta) H' \tfrac32\Delta\lambda\, s_{tr}/q_{tr}

    (Simo and Hughes, Computational Inelasticity, Box 3.2; thesis ch. 5.2.5).
    The stress is rotated with the same Hughes-Winget rotation as the Hill48 kernel.
    """
    n = stress.shape[0]
    want_dep = dep_out.shape[0] == n
    nchunk = (n + CHUNK - 1) // CHUNK
    for ic in prange(nchunk):
        rw = np.empty((3, 3))
        sig = np.empty(6)
        alp = np.empty(6)
        old = np.empty(6)
        s = np.empty(6)
        for i in range(ic * CHUNK, min(n, (ic + 1) * CHUNK)):
            _vm_point(i, stress, rho, e, eps_p, history, D, W, dt, lam, mu, sigma_y, hp,
                      beta, c_out, dep_out, want_dep, rw, sig, alp, old, s)


@njit(cache=True, inline="always")
def _vm_point(i, stress, rho, e, eps_p, history, D, W, dt, lam, mu, sigma_y, hp, beta,
              c_out, dep_out, want_dep, rw, sig, alp, old, s):
    """One point of :func:`von_mises_update` (scratch arrays from the caller)."""
    if True:
        _cayley(W[i], dt, rw)
        d = D[i]
        for k in range(6):
            sig[k] = stress[i, k]
            alp[k] = history[i, k]
        for k in range(6):
            old[k] = sig[k]
        _rot_out(sig, rw)
        _rot_out(alp, rw)
        trd = d[0, 0] + d[1, 1] + d[2, 2]
        sig[0] += dt * (lam * trd + 2.0 * mu * d[0, 0])
        sig[1] += dt * (lam * trd + 2.0 * mu * d[1, 1])
        sig[2] += dt * (lam * trd + 2.0 * mu * d[2, 2])
        sig[3] += dt * mu * (d[0, 1] + d[1, 0])
        sig[4] += dt * mu * (d[1, 2] + d[2, 1])
        sig[5] += dt * mu * (d[0, 2] + d[2, 0])
        m = (sig[0] + sig[1] + sig[2]) / 3.0
        for k in range(6):
            s[k] = sig[k] - alp[k]
        ms = (s[0] + s[1] + s[2]) / 3.0
        s[0] -= ms
        s[1] -= ms
        s[2] -= ms
        qtr = np.sqrt(1.5 * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]
                             + 2.0 * (s[3] * s[3] + s[4] * s[4] + s[5] * s[5])))
        R = sigma_y + beta * hp * eps_p[i]
        dlam = 0.0
        if qtr > R:
            dlam = (qtr - R) / (3.0 * mu + hp)
            fac = 1.0 - 3.0 * mu * dlam / qtr
            ck = 2.0 / 3.0 * (1.0 - beta) * hp
            # dev(sigma) = dev(sigma_tr) - 2 mu dlam n = fac xi_tr + dev(alpha_n)
            tra = (alp[0] + alp[1] + alp[2]) / 3.0
            for k in range(6):
                sig[k] = fac * s[k] + alp[k]
            for k in range(3):
                sig[k] += m - tra
            for k in range(6):
                alp[k] += ck * dlam * 1.5 * s[k] / qtr   # Prager, n = 3/2 xi/q
                s[k] *= fac
            eps_p[i] += dlam
        if want_dep:
            for k in range(6):
                dep_out[i, k] = 0.0
            if dlam > 0.0:
                qq = np.sqrt(1.5 * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]
                                    + 2.0 * (s[3] * s[3] + s[4] * s[4] + s[5] * s[5])))
                for k in range(6):
                    dep_out[i, k] = 1.5 * dlam * s[k] / qq
        history[i, 7] = dlam
        pw_old = (old[0] * d[0, 0] + old[1] * d[1, 1] + old[2] * d[2, 2]
                  + old[3] * (d[0, 1] + d[1, 0]) + old[4] * (d[1, 2] + d[2, 1])
                  + old[5] * (d[0, 2] + d[2, 0]))
        pw_new = (sig[0] * d[0, 0] + sig[1] * d[1, 1] + sig[2] * d[2, 2]
                  + sig[3] * (d[0, 1] + d[1, 0]) + sig[4] * (d[1, 2] + d[2, 1])
                  + sig[5] * (d[0, 2] + d[2, 0]))
        e[i] += 0.5 * dt * (pw_old + pw_new) / rho[i]
        for k in range(6):
            stress[i, k] = sig[k]
            history[i, k] = alp[k]
        c_out[i] = np.sqrt((lam + 2.0 * mu) / rho[i])
