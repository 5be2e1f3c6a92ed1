"""Throughput of the explicit FE step: element updates per second, with the time shares.

A box of hexahedra (default 40 x 40 x 32 = 51 200 cells, 2x2x2 Gauss points, linear
elastic steel) is stepped N times through ``fenics_sph.Simulation``; the same elements are
then stepped by a hand-written Numba loop (geometry, gradients, Jaumann update and
internal-force scatter in one pass) as the reference. Run serially and on 2 ranks:

    .venv/bin/python benchmarks/explicit_fe.py
    mpirun -n 2 --oversubscribe .venv/bin/python benchmarks/explicit_fe.py

Prints element updates per second of both, their ratio, and the shares of the UFL step.
A measurement, not a test.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from mpi4py import MPI
from numba import njit

import basix
import fenics_sph as fs
from fenics_sph import _compat
from fenics_sph.materials._kernels import linear_elastic_update  # noqa: F401  (warm cache)


@njit(cache=True)
def reference_step(x, v, cells, dndxi, w, stress, lam, mu, dt, f):
    """One explicit step of Q1 hexahedra with 8-point quadrature, by hand: current
    Jacobian, shape gradients, L = grad v, Jaumann + Hooke update, f_int scatter."""
    f[:] = 0.0
    nq = w.shape[0]
    J = np.empty((3, 3))
    Ji = np.empty((3, 3))
    dndx = np.empty((8, 3))
    L = np.empty((3, 3))
    s = np.empty((3, 3))
    new = np.empty((3, 3))
    xe = np.empty((8, 3))
    ve = np.empty((8, 3))
    fe = np.empty((8, 3))
    for c in range(cells.shape[0]):
        for a in range(8):
            for i in range(3):
                xe[a, i] = x[cells[c, a], i]
                ve[a, i] = v[cells[c, a], i]
                fe[a, i] = 0.0
        for q in range(nq):
            for i in range(3):
                for j in range(3):
                    acc = 0.0
                    for a in range(8):
                        acc += xe[a, i] * dndxi[q, a, j]
                    J[i, j] = acc
            det = (J[0, 0] * (J[1, 1] * J[2, 2] - J[1, 2] * J[2, 1])
                   - J[0, 1] * (J[1, 0] * J[2, 2] - J[1, 2] * J[2, 0])
                   + J[0, 2] * (J[1, 0] * J[2, 1] - J[1, 1] * J[2, 0]))
            inv = 1.0 / det
            Ji[0, 0] = (J[1, 1] * J[2, 2] - J[1, 2] * J[2, 1]) * inv
            Ji[0, 1] = (J[0, 2] * J[2, 1] - J[0, 1] * J[2, 2]) * inv
            Ji[0, 2] = (J[0, 1] * J[1, 2] - J[0, 2] * J[1, 1]) * inv
            Ji[1, 0] = (J[1, 2] * J[2, 0] - J[1, 0] * J[2, 2]) * inv
            Ji[1, 1] = (J[0, 0] * J[2, 2] - J[0, 2] * J[2, 0]) * inv
            Ji[1, 2] = (J[0, 2] * J[1, 0] - J[0, 0] * J[1, 2]) * inv
            Ji[2, 0] = (J[1, 0] * J[2, 1] - J[1, 1] * J[2, 0]) * inv
            Ji[2, 1] = (J[0, 1] * J[2, 0] - J[0, 0] * J[2, 1]) * inv
            Ji[2, 2] = (J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]) * inv
            for a in range(8):
                for j in range(3):
                    dndx[a, j] = (dndxi[q, a, 0] * Ji[0, j] + dndxi[q, a, 1] * Ji[1, j]
                                  + dndxi[q, a, 2] * Ji[2, j])
            for i in range(3):
                for j in range(3):
                    acc = 0.0
                    for a in range(8):
                        acc += ve[a, i] * dndx[a, j]
                    L[i, j] = acc
            k = c * nq + q
            st = stress[k]
            s[0, 0], s[1, 1], s[2, 2] = st[0], st[1], st[2]
            s[0, 1] = s[1, 0] = st[3]
            s[1, 2] = s[2, 1] = st[4]
            s[0, 2] = s[2, 0] = st[5]
            tr = L[0, 0] + L[1, 1] + L[2, 2]
            for i in range(3):
                for j in range(3):
                    rot = 0.0
                    for m in range(3):
                        wim = 0.5 * (L[i, m] - L[m, i])
                        wmj = 0.5 * (L[m, j] - L[j, m])
                        rot += wim * s[m, j] - s[i, m] * wmj
                    d = 0.5 * (L[i, j] + L[j, i])
                    new[i, j] = s[i, j] + dt * (rot + 2.0 * mu * d)
                new[i, i] += dt * lam * tr
            st[0], st[1], st[2] = new[0, 0], new[1, 1], new[2, 2]
            st[3], st[4], st[5] = new[0, 1], new[1, 2], new[0, 2]
            wd = w[q] * abs(det)
            for a in range(8):
                for i in range(3):
                    fe[a, i] += wd * (new[i, 0] * dndx[a, 0] + new[i, 1] * dndx[a, 1]
                                      + new[i, 2] * dndx[a, 2])
        for a in range(8):
            for i in range(3):
                f[cells[c, a], i] += fe[a, i]


def q1_gradients(points):
    """Reference gradients (nq, 8, 3) of the Q1 hexahedron in dolfinx's vertex order."""
    el = basix.create_element(basix.ElementFamily.P, basix.CellType.hexahedron, 1)
    tab = el.tabulate(1, points)  # (4, nq, 8, 1)
    return np.ascontiguousarray(np.moveaxis(tab[1:, :, :, 0], 0, -1))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, nargs=3, default=[40, 40, 32])
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--quadrature-degree", type=int, default=2,
                   help="2: 2x2x2 Gauss points; 1: one point with hourglass control "
                        "(the reference loop stays 8-point)")
    args = p.parse_args()
    comm = MPI.COMM_WORLD
    mesh = _compat.create_box(comm, [[0, 0, 0], [1.0, 1.0, 0.8]], args.n, "hexahedron")
    steel = fs.materials.LinearElastic(E=210e9, nu=0.28, rho=7830.0)
    body = fs.explicit.ExplicitBody(mesh, steel, bulk_viscosity=(0.0, 0.0),
                                    quadrature_degree=args.quadrature_degree)
    rng = np.random.default_rng(0)
    body.initial_velocity(lambda x: 1e-2 * rng.standard_normal((3, x.shape[1])))
    sim = fs.Simulation([body])
    for _ in range(3):  # JIT and first-touch
        sim.step()
    for k in body.timings:
        body.timings[k] = 0.0
    comm.barrier()
    t0 = time.perf_counter()
    for _ in range(args.steps):
        sim.step()
    comm.barrier()
    t_ufl = (time.perf_counter() - t0) / args.steps
    ncells_local = body.num_cells
    ncells = comm.allreduce(ncells_local)

    # the reference: same local cells, same quadrature, same physics
    pts, wts = _compat.quadrature_points(mesh, 2)
    dndxi = q1_gradients(pts)
    x = mesh.geometry.x.copy()
    cells = _compat.geometry_dofmap(mesh)[:ncells_local].astype(np.int64)
    v = 1e-2 * rng.standard_normal(x.shape)
    stress = np.zeros((ncells_local * len(wts), 6))
    f = np.zeros_like(x)
    reference_step(x, v, cells, dndxi, wts, stress, steel.lam, steel.mu, 1e-7, f)
    comm.barrier()
    t0 = time.perf_counter()
    for _ in range(args.steps):
        reference_step(x, v, cells, dndxi, wts, stress, steel.lam, steel.mu, 1e-7, f)
        x += 1e-7 * v
    comm.barrier()
    t_ref = (time.perf_counter() - t0) / args.steps

    shares = {k: comm.allreduce(t, op=MPI.MAX) / args.steps / t_ufl
              for k, t in body.timings.items()}
    if comm.rank == 0:
        print(f"dolfinx {_compat.DOLFINX_VERSION}, {comm.size} rank(s), {ncells} hexahedra, "
              f"{body.nqp} quadrature point(s) (reference: 8), {args.steps} steps")
        print(f"UFL-assembled step : {t_ufl * 1e3:8.2f} ms/step, "
              f"{ncells / t_ufl / 1e6:6.3f} M element-updates/s "
              f"({ncells / t_ufl / comm.size / 1e6:.3f} M per rank)")
        print(f"hand-written Numba : {t_ref * 1e3:8.2f} ms/step, "
              f"{ncells / t_ref / 1e6:6.3f} M element-updates/s")
        print(f"ratio UFL / Numba  : {t_ufl / t_ref:8.2f}")
        print("shares of the UFL step: " + ", ".join(f"{k} {100 * v:.0f}%"
                                                     for k, v in shares.items()))


if __name__ == "__main__":
    main()
