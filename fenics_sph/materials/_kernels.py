"""Numba kernels of the material models: pure functions of arrays and scalars.

Stress arrays are Voigt ``(n, 6)`` in the order (xx, yy, zz, xy, yz, zx); ``D`` and ``W``
are ``(n, 3, 3)``.
"""

from __future__ import annotations

from numba import njit, prange

from fenics_sph.materials._eos import (MURNAGHAN, eos_pressure, eos_sound_speed,
                                      murnaghan_pressure_sound_speed)


@njit(cache=True, inline="always")
def jaumann_rotation_scalar(s0, s1, s2, s3, s4, s5, w01, w12, w02, dt):
    """The Jaumann rotation ``s + (W s - s W) dt`` of a Voigt stress, on scalars (no
    allocation); ``w01 = W[0, 1]``, ``w12 = W[1, 2]``, ``w02 = W[0, 2]`` (W skew)."""
    # (W s - s W)_ab with W = [[0, w01, w02], [-w01, 0, w12], [-w02, -w12, 0]]
    r00 = 2.0 * (w01 * s3 + w02 * s5)
    r11 = 2.0 * (-w01 * s3 + w12 * s4)
    r22 = 2.0 * (-w02 * s5 - w12 * s4)
    r01 = w01 * (s1 - s0) + w02 * s4 + w12 * s5
    r12 = -w01 * s5 + w12 * (s2 - s1) - w02 * s3
    r02 = w01 * s4 + w02 * (s2 - s0) - w12 * s3
    return (s0 + dt * r00, s1 + dt * r11, s2 + dt * r22, s3 + dt * r01, s4 + dt * r12,
            s5 + dt * r02)


@njit(cache=True, parallel=True)
def linear_elastic_update(stress, rho, e, D, W, dt, lam, mu):
    """Hypoelastic update with the Jaumann rate, and the energy equation.

    .. math:: \\sigma^{n} = \\sigma^{n-1} + (W\\sigma - \\sigma W)\\Delta t
              + (\\lambda\\,\\mathrm{tr}D\\, I + 2\\mu D)\\Delta t,\\qquad
              \\Delta e = \\frac{\\Delta t}{\\rho}\\,\\bar\\sigma : D

    with :math:`\\bar\\sigma` the mean of the old and new stress.
    References: thesis ch. 2.7 (Fig. 2.2) and ch. 4.2.

    Args:
        stress: (n, 6) Voigt Cauchy stress, Pa, updated in place.
        rho: (n,) current density, kg/m^3.
        e: (n,) specific internal energy, J/kg, updated in place.
        D, W: (n, 3, 3) rate of deformation and spin, 1/s.
        dt: time increment, s.
        lam, mu: Lame constants, Pa.
    """
    n = stress.shape[0]
    for i in prange(n):
        o0, o1, o2 = stress[i, 0], stress[i, 1], stress[i, 2]
        o3, o4, o5 = stress[i, 3], stress[i, 4], stress[i, 5]
        d00, d11, d22 = D[i, 0, 0], D[i, 1, 1], D[i, 2, 2]
        d01, d12, d02 = D[i, 0, 1], D[i, 1, 2], D[i, 0, 2]
        n0, n1, n2, n3, n4, n5 = jaumann_rotation_scalar(o0, o1, o2, o3, o4, o5, W[i, 0, 1],
                                                         W[i, 1, 2], W[i, 0, 2], dt)
        ltr = lam * (d00 + d11 + d22)
        n0 += dt * (ltr + 2.0 * mu * d00)
        n1 += dt * (ltr + 2.0 * mu * d11)
        n2 += dt * (ltr + 2.0 * mu * d22)
        n3 += dt * 2.0 * mu * d01
        n4 += dt * 2.0 * mu * d12
        n5 += dt * 2.0 * mu * d02
        stress[i, 0], stress[i, 1], stress[i, 2] = n0, n1, n2
        stress[i, 3], stress[i, 4], stress[i, 5] = n3, n4, n5
        power = ((o0 + n0) * d00 + (o1 + n1) * d11 + (o2 + n2) * d22
                 + 2.0 * ((o3 + n3) * d01 + (o4 + n4) * d12 + (o5 + n5) * d02))
        e[i] += 0.5 * dt * power / rho[i]


@njit(cache=True, parallel=True, error_model="numpy")
def fluid_update(stress, rho, e, D, W, dt, kind, params, rho0, viscosity, c):
    """Stress of a fluid: EOS pressure plus an optional Newtonian viscous stress.

    .. math:: \\sigma = -p(\\rho, e) I + 2\\eta\\,\\mathrm{dev}(D)

    The energy equation uses the mean of old and new stress; ``p`` is evaluated with the
    energy predicted from the old stress (one explicit predictor, as in DYNA3D). The sound
    speed of the new state goes into ``c`` (n,), m/s. (Tait/Murnaghan with a whole
    exponent such as 7 takes its powers by multiplication, ``_eos._power``: half the time of
    this loop went to two ``pow`` calls per point.)
    """
    n = stress.shape[0]
    for i in prange(n):
        d00, d11, d22 = D[i, 0, 0], D[i, 1, 1], D[i, 2, 2]
        d01, d12, d02 = D[i, 0, 1], D[i, 1, 2], D[i, 0, 2]
        p_old = (stress[i, 0] * d00 + stress[i, 1] * d11 + stress[i, 2] * d22
                 + 2.0 * (stress[i, 3] * d01 + stress[i, 4] * d12 + stress[i, 5] * d02))
        e_pred = e[i] + dt * p_old / rho[i]
        cs = 0.0
        if kind == MURNAGHAN:           # p and c of the density alone: one power for both
            p, cs = murnaghan_pressure_sound_speed(params, rho0, rho[i])
        else:
            p = eos_pressure(kind, params, rho0, rho[i], e_pred)
        tr3 = (d00 + d11 + d22) / 3.0
        n0 = -p + 2.0 * viscosity * (d00 - tr3)
        n1 = -p + 2.0 * viscosity * (d11 - tr3)
        n2 = -p + 2.0 * viscosity * (d22 - tr3)
        n3 = 2.0 * viscosity * d01
        n4 = 2.0 * viscosity * d12
        n5 = 2.0 * viscosity * d02
        p_new = n0 * d00 + n1 * d11 + n2 * d22 + 2.0 * (n3 * d01 + n4 * d12 + n5 * d02)
        e[i] += 0.5 * dt * (p_old + p_new) / rho[i]
        stress[i, 0], stress[i, 1], stress[i, 2] = n0, n1, n2
        stress[i, 3], stress[i, 4], stress[i, 5] = n3, n4, n5
        c[i] = cs if kind == MURNAGHAN else eos_sound_speed(kind, params, rho0, rho[i], e[i])
