"""The contact potential between bodies (thesis ch. 3.2 and 4.4.5; theory.md section 5)."""

from __future__ import annotations

import itertools
import math

import numpy as np
from mpi4py import MPI

from fenics_sph.coupling import _kernels
from fenics_sph.coupling.participants import contact_points
from fenics_sph.particles.kernels import kernel_kind, neighbours

__all__ = ["ContactPotential"]


class ContactPotential:
    r"""Repulsive contact between the particles (and FE boundary vertices) of different
    bodies, from a pair potential; no surfaces or normals are needed.

    For a point ``i`` of one body and ``j`` of another, closer than the mean initial
    spacing ``dp_ij``:

    .. math:: E_{ij} = K V_i V_j W(dp_{ij}) \left[w^n - 1 - s\,n\,(w - 1)\right],\quad
              w = \frac{W(r_{ij})}{W(dp_{ij})},\qquad f_i = -\nabla_i E_{ij} = -f_j

    with ``s = 0`` for the thesis's potential (``form="thesis"``), whose force jumps from
    zero to ``n K V_i V_j |W'(dp)|`` (``2K`` per unit area for the 1D cubic spline with
    ``h = dp``) as a pair comes within ``dp``, and ``s = 1`` (``form="smooth"``, the
    default), which removes the tangent at ``r = dp`` so the force grows from zero: no
    chatter of the contact points and the energy is kept (demos/contact_bar_impact.py).

    Pairs are searched within ``2 h_ij``; the force acts only while ``r_ij < dp_ij``, so
    bodies that start touching (gap = spacing) feel no force at t = 0. FE bodies take part
    through their boundary vertices: volume from the lumped mass, spacing the local edge
    length, and the forces go into the FE force vector at those vertices' (owned) dofs in
    the same step as the internal forces.

    Args:
        K: stiffness, Pa (> 0); state it as a fraction of a natural scale such as
            ``rho0 c0^2`` of the softer body.
        n: exponent of the potential (>= 1; 4 in the thesis).
        persistency: zero force while a pair separates (ch. 6.2.3). This dissipates
            energy, reported as ``dissipated``.
        pairs: the body-name pairs in contact (default every two different bodies).
        kernel: ``"cubic"`` or ``"wendland"``.
        overlap: at t = 0, refuse pairs closer than ``overlap * dp_ij`` (default 0.5):
            bodies that interpenetrate by configuration.
        form: ``"smooth"`` (default: force continuous at ``r = dp``) or ``"thesis"``
            (Eq. 3.1-3.20 as printed: a force jump at ``r = dp``).

    References: thesis ch. 3.2 (Eq. 3.1-3.20), 4.4.5, 6.2.3.
    """

    def __init__(self, K: float, n: float = 4, persistency: bool = False, pairs=None,
                 kernel: str = "cubic", overlap: float = 0.5, form: str = "smooth"):
        try:
            K = float(K)
            n = float(n)
        except (TypeError, ValueError):
            raise TypeError(f"K and n must be real numbers, got K={K!r}, n={n!r}") from None
        if not (math.isfinite(K) and K > 0.0):
            raise ValueError(f"K={K!r}: the contact stiffness must be > 0 Pa")
        if not n >= 1.0:
            raise ValueError(f"n={n!r}: the exponent must be >= 1")
        if form not in ("smooth", "thesis"):
            raise ValueError(f"form={form!r}: must be 'smooth' or 'thesis'")
        self.form = form
        self._shift = 1.0 if form == "smooth" else 0.0
        if not 0.0 <= overlap < 1.0:
            raise ValueError(f"overlap={overlap!r}: must lie in [0, 1)")
        self.K, self.n = K, n
        self.persistency = bool(persistency)
        self.pairs = None if pairs is None else [tuple(p) for p in pairs]
        self.kind = kernel_kind(kernel)
        self.overlap = float(overlap)
        self._points: dict[str, object] = {}
        self._pairs: list[tuple[str, str]] = []
        self._energy = 0.0
        self._dt = math.inf
        self.active_pairs = 0
        self.work = 0.0        # work of the contact forces on the bodies, J
        self._energy0 = None
        self._prev = None      # (forces^(n), x^(n), x^(n-1)) per body, for the work
        self.resultants: dict[tuple[str, str], np.ndarray] = {}

    # -- set-up -------------------------------------------------------------------------
    def initialize(self, bodies) -> None:
        names = [b.name for b in bodies]
        if self.pairs is None:
            self._pairs = list(itertools.combinations(names, 2))
        else:
            for a, b in self.pairs:
                for nm in (a, b):
                    if nm not in names:
                        raise ValueError(f"pairs: no body named {nm!r} in the simulation "
                                         f"(bodies: {names})")
                if a == b:
                    raise ValueError(f"pairs: ({a!r}, {b!r}) pairs a body with itself")
            self._pairs = list(self.pairs)
        used = {nm for p in self._pairs for nm in p}
        self._points = {b.name: contact_points(b) for b in bodies if b.name in used}
        dims = {p.dim for p in self._points.values()}
        if len(dims) > 1:
            raise ValueError(f"bodies in contact have different dimensions {sorted(dims)}")
        self.comm = bodies[0].comm
        # bodies that interpenetrate by configuration
        for a, b in self._pairs:
            ta, tb = self._points[a], self._points[b]
            xa, _, _, _, dpa, ha = ta.arrays()
            xb, _, _, _, dpb, hb = tb.arrays()
            msg = None
            if len(xa) and len(xb):
                nl = neighbours(xa, ha, xb, hb, support=2.0)
                i, j = _kernels.close_pairs(xa, dpa, xb, dpb, nl.offsets, nl.indices,
                                            xa.shape[1], self.overlap)
                if i >= 0:
                    msg = (f"bodies {a!r} and {b!r} overlap at t = 0: point {i} of {a!r} at "
                           f"{xa[i].tolist()} and point {j} of {b!r} at {xb[j].tolist()} are "
                           f"closer than {self.overlap} x their spacing")
            msgs = [m for m in self.comm.allgather(msg) if m]
            if msgs:
                raise ValueError(msgs[0])

    # -- protocol -----------------------------------------------------------------------
    def add_forces(self, bodies) -> None:
        """Add the contact forces of the current positions into the bodies' force arrays
        (collective). FE vertices are distributed over the ranks and serve as the query
        points, so every pair is computed once; the forces they put on a replicated
        particle body are summed over the ranks."""
        comm = self.comm
        arrays = {nm: p.arrays() for nm, p in self._points.items()}
        forces = {nm: np.zeros((p.n, p.dim)) for nm, p in self._points.items()}
        energy = np.zeros(2)  # (computed once on every rank, split over the ranks)
        active = np.zeros(2)
        dt_min = math.inf
        self.resultants = {}
        for a, b in self._pairs:
            pa, pb = self._points[a], self._points[b]
            if pb.distributed and not pa.distributed:
                a, b, pa, pb = b, a, pb, pa
            xa, va, Va, ma, dpa, ha = arrays[a]
            src = arrays[b]
            offset = 0
            if pb.distributed and comm.size > 1:  # FE-FE: every rank sees all of b
                counts = comm.allgather(pb.n)
                offset = sum(counts[: comm.rank])
                src = tuple(np.concatenate(comm.allgather(np.ascontiguousarray(arr)))
                            for arr in src)
            xb, vb, Vb, mb, dpb, hb = src
            fa = np.zeros_like(xa)
            fb = np.zeros_like(xb)
            e, dt, act = 0.0, math.inf, 0
            if len(xa) and len(xb):
                nl = neighbours(xa, ha, xb, hb, support=2.0, sort=False)
                e, dt, act = _kernels.contact_forces(
                    xa, va, Va, ma, dpa, ha, xb, vb, Vb, mb, dpb, hb, nl.offsets, nl.indices,
                    xa.shape[1], self.kind, self.K, self.n, self.persistency, fa, fb,
                    self._shift)
            dt_min = min(dt_min, dt)
            split = 1 if pa.distributed else 0
            energy[split] += e
            active[split] += act
            if pa.distributed and comm.size > 1:  # the queries are split over the ranks
                tot = np.empty_like(fb)
                comm.Allreduce(fb, tot, op=MPI.SUM)
                fb = tot
            forces[a] += fa
            forces[b] += fb[offset: offset + pb.n]
            res = fa.sum(axis=0)
            if pa.distributed and comm.size > 1:
                res = comm.allreduce(res, op=MPI.SUM)
            self.resultants[(a, b)] = res
            self.resultants[(b, a)] = -res
        for nm, p in self._points.items():
            p.add_forces(forces[nm])
        split = np.array([energy[1], active[1]])
        glob = np.empty_like(split)
        comm.Allreduce(split, glob, op=MPI.SUM)
        self._energy = energy[0] + glob[0]
        self.active_pairs = int(active[0] + glob[1])
        self._dt = comm.allreduce(dt_min, op=MPI.MIN)
        self._accumulate_work(forces, arrays)
        if self._energy0 is None:
            self._energy0 = self._energy

    def _accumulate_work(self, forces, arrays) -> None:
        """Work of the previous step's contact forces, ``f^(n-1) . (x^n - x^(n-2)) / 2``
        (the displacement a central-difference force drives; ``x^(-1) = x^0``)."""
        w = 0.0
        x_now = {nm: np.array(arrays[nm][0], copy=True) for nm in self._points}
        if self._prev is not None:
            f_prev, x_prev, x_prevprev = self._prev
            for nm, p in self._points.items():
                if not p.distributed and self.comm.rank != 0:
                    continue  # a replicated body's work is counted once
                w += 0.5 * float(np.sum(f_prev[nm] * (x_now[nm] - x_prevprev[nm])))
            self.work += self.comm.allreduce(w, op=MPI.SUM)
            self._prev = (forces, x_now, x_prev)
        else:
            self._prev = (forces, x_now, x_now)

    def critical_dt(self, bodies) -> float:
        """Stable time step of the contact springs active at the last force evaluation:
        ``sqrt(mu / k)`` with ``k = d2E/dr2`` and ``mu`` the reduced mass, s."""
        return self._dt

    def energies(self) -> dict[str, float]:
        """``energy`` (potential, J), ``work`` (of the contact forces, J) and
        ``dissipated`` (``-(work + energy - energy at t = 0)``; zero up to the time
        discretisation without persistency)."""
        e0 = self._energy0 or 0.0
        return {"energy": self._energy, "work": self.work,
                "dissipated": -(self.work + self._energy - e0) if self.persistency else 0.0}
