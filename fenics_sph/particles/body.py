r"""The particle body: SPH arrays and the body protocol of :class:`fenics_sph.Simulation`.

A :class:`ParticleBody` holds the owned particles of one body (every rank holds all
particles for now; the layout is owned rows first, then ghost rows, so a later MPI halo can
be appended like the symmetry ghosts are). One step of the central-difference loop
(theory.md section 3, thesis Fig. 2.2):

* :meth:`ParticleBody.update_state` ``(dt^(n-1/2))``: positions at the half step
  ``x^(n-1/2) = x^n - dt/2 v^(n-1/2)``, velocity gradient (Eq. 2.152), density by
  continuity (Eq. 2.114) or summation (Eq. 2.113), the material update (Jaumann rate);
* :meth:`ParticleBody.compute_forces`: the momentum equation (Eq. 2.144) with Monaghan's
  viscosity and gravity at ``x^n``;
* :meth:`ParticleBody.advance`: ``a = f/m``, ``v^(n+1/2)``, prescribed velocities,
  XSPH, ``x^(n+1)``.

The Python layer here only orchestrates: every loop over particles or pairs is a Numba
kernel in :mod:`fenics_sph.particles._kernels` or a vectorised NumPy expression.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Callable

import numba
import numpy as np
from mpi4py import MPI

from fenics_sph.errors import SimulationError
from fenics_sph.materials.base import Material
from fenics_sph.particles import _kernels as K
from fenics_sph.particles.kernels import NeighbourList, hrule_code, kernel_kind, neighbours

__all__ = ["ParticleBody"]

_TIMERS = ("neighbours", "density", "forces", "integration")


def _as_points(name: str, a, dim: int | None = None) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[1] not in (1, 2, 3):
        raise ValueError(f"{name}: expected shape (n, dim) with dim in 1..3, got {a.shape}")
    if dim is not None and a.shape[1] != dim:
        raise ValueError(f"{name}: has {a.shape[1]} coordinates per particle but dim={dim}")
    return np.ascontiguousarray(a)


def _per_particle(name: str, value, n: int, *, positive: bool = True) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim > 1 or (a.ndim == 1 and a.shape[0] != n):
        raise ValueError(f"{name}: a scalar or shape ({n},) expected, got shape {a.shape}")
    a = np.ascontiguousarray(np.broadcast_to(a, (n,)), dtype=float).copy()
    if not np.all(np.isfinite(a)):
        bad = int(np.flatnonzero(~np.isfinite(a))[0])
        raise ValueError(f"{name}: must be finite (particle {bad} is {a[bad]!r})")
    if positive and np.any(a <= 0.0):
        bad = int(np.flatnonzero(a <= 0.0)[0])
        raise ValueError(f"{name}: must be > 0 (particle {bad} has {a[bad]!r}); "
                         f"allowed range (0, inf)")
    return a


class ParticleBody:
    r"""A body of SPH particles (fluid or solid) for :class:`fenics_sph.Simulation`.

    Args:
        positions: initial positions, m, shape (n, dim), dim in 1..3.
        velocities: initial velocities, m/s, shape (n, dim) (default at rest).
        masses: particle masses, kg (scalar or (n,)); or give ``volumes`` instead.
        volumes: particle volumes, m^dim (then ``m = V rho``).
        h: smoothing lengths, m (scalar or (n,)); must be >= spacing/2.
        spacing: initial particle spacing ``dp``, m (scalar or (n,)); used for the input
            checks, the contact distance of the coupling and the duplicate check.
        material: a :class:`fenics_sph.materials.Material` (``Fluid``, ``LinearElastic``...).
        density: initial densities, kg/m^3 (default ``material.rho0``).
        dim: the space dimension (checked against ``positions``; default from the array).
        name: the body's name in the simulation.
        comm: MPI communicator (default ``MPI.COMM_WORLD``); particles are replicated.
        kernel: ``"cubic"`` (B-spline) or ``"wendland"`` (C2); support radius 2h.
        h_rule: pair smoothing length ``"mean"`` (``(h_i+h_j)/2``) or ``"max"``.
        alpha, beta: Monaghan's artificial viscosity coefficients (Eq. 4.10), >= 0.
        density_method: ``"continuity"`` (Eq. 2.114) or ``"summation"`` (Eq. 2.113).
        shepard: Shepard-normalise the summation density (Eq. 2.103).
        corrected: use the corrected gradient ``C_i grad W`` in the strain rate and the
            momentum equation (normalised corrected SPH, ch. 2.5).
        formulation: ``"updated"`` (Eulerian kernel) or ``"total_lagrangian"`` (ch. 8:
            reference kernel, ``F``, nominal stress; neighbours fixed at the start).
        gravity: body acceleration, m/s^2, length dim (default none).
        xsph: XSPH coefficient epsilon (0 = off; 0.5 is Monaghan's value).
        courant: Courant number of :meth:`critical_dt` (``dt = courant h/(c + |v|)``),
            applied before the Simulation's own ``dt_scale``; default 0.3.
        variable_h: let h follow the density, ``h = h_0 (rho_0/rho)^(1/dim)``.
        domain: ``(lower, upper)`` corners, m: a particle outside stops the run.
        skin: Verlet skin of the neighbour list, a fraction of 2h (default 0.1): the list
            is rebuilt only when particles have moved far enough to need it.
        damping: velocity damping coefficient ``c_d``, 1/s (``a -= c_d v``): dynamic
            relaxation to let a body settle (e.g. a water column under gravity). It
            dissipates energy, reported as ``damping_work``. Default 0 (off).
        damping_until: time, s, after which the damping stops (default: never).

    References: thesis ch. 2 (SPH, Eq. 2.113-2.152), ch. 4.3 (the DYNA3D SPH), ch. 8 (TLSPH).
    """

    def __init__(self, positions, velocities=None, *, masses=None, volumes=None, h, spacing,
                 material: Material, density=None, dim: int | None = None,
                 name: str = "particles", comm: MPI.Comm | None = None,
                 kernel: str = "cubic", h_rule: str = "mean", alpha: float = 1.0,
                 beta: float = 2.0, density_method: str = "continuity", shepard: bool = False,
                 corrected: bool = False, formulation: str = "updated",
                 gravity: Sequence[float] | None = None, xsph: float = 0.0,
                 courant: float = 0.3, variable_h: bool = False, domain=None,
                 skin: float = 0.1, damping: float = 0.0, damping_until: float | None = None):
        if dim is not None and int(dim) not in (1, 2, 3):
            raise ValueError(f"dim={dim!r}: must be 1, 2 or 3")
        x = _as_points("positions", positions, None if dim is None else int(dim))
        n, d = x.shape
        if n == 0:
            raise ValueError("positions: give at least one particle")
        if not np.all(np.isfinite(x)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(x), axis=1))[0])
            raise ValueError(f"positions: particle {bad} has non-finite coordinates {x[bad]}")
        self.dim = d
        if velocities is None:
            v = np.zeros_like(x)
        else:
            v = np.array(velocities, dtype=float)
            if v.ndim == 1 and d == 1:
                v = v[:, None]
            if v.shape != x.shape:
                raise ValueError(f"velocities: shape {x.shape} expected (as positions), "
                                 f"got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError("velocities: must be finite")
        if not isinstance(material, Material):
            raise TypeError(f"material must be a fenics_sph.materials.Material, got {material!r}")
        self.material = material
        rho = _per_particle("density", material.rho0 if density is None else density, n)
        if (masses is None) == (volumes is None):
            raise ValueError("give exactly one of masses (kg) or volumes (m^dim)")
        if masses is not None:
            m = _per_particle("masses", masses, n)
        else:
            m = _per_particle("volumes", volumes, n) * rho
        hh = _per_particle("h", h, n)
        dp = _per_particle("spacing", spacing, n)
        if np.any(hh < 0.5 * dp):
            bad = int(np.flatnonzero(hh < 0.5 * dp)[0])
            raise ValueError(f"h: must be >= spacing/2 (particle {bad}: h={hh[bad]!r}, "
                             f"spacing={dp[bad]!r}); allowed range [spacing/2, inf)")
        self.name = str(name)
        self.comm = comm if comm is not None else MPI.COMM_WORLD
        self.kernel = kernel
        self._kind = kernel_kind(kernel)
        self.h_rule = h_rule
        self._hrule = hrule_code(h_rule)
        for nm, val in (("alpha", alpha), ("beta", beta), ("xsph", xsph),
                        ("damping", damping)):
            if not (np.isfinite(val) and val >= 0.0):
                raise ValueError(f"{nm}={val!r}: must be a finite number >= 0")
        self.alpha, self.beta, self.xsph = float(alpha), float(beta), float(xsph)
        self.damping = float(damping)
        self.damping_until = None if damping_until is None else float(damping_until)
        self.damping_work = 0.0
        if density_method not in ("continuity", "summation"):
            raise ValueError(f"density_method={density_method!r}: must be 'continuity' or "
                             "'summation'")
        self.density_method = density_method
        self.shepard = bool(shepard)
        self.corrected = bool(corrected)
        if formulation not in ("updated", "total_lagrangian"):
            raise ValueError(f"formulation={formulation!r}: must be 'updated' or "
                             "'total_lagrangian'")
        self.formulation = formulation
        if not 0.0 < float(courant) <= 1.0:
            raise ValueError(f"courant={courant!r}: must lie in (0, 1]")
        self.courant = float(courant)
        if not 0.0 <= float(skin) <= 1.0:
            raise ValueError(f"skin={skin!r}: must lie in [0, 1]")
        self.skin = float(skin)
        #: ``"once"`` (default): the plain pair loops evaluate each pair once and add it to
        #: both particles; ``"gather"``: from both sides (the corrected form always does)
        self.pair_mode = "once"
        self.variable_h = bool(variable_h)
        g = np.zeros(d)
        if gravity is not None:
            g = np.asarray(gravity, dtype=float).reshape(-1)
            if g.shape != (d,):
                raise ValueError(f"gravity: {d} components expected (dim={d}), got {g.shape[0]}")
        self.gravity = g
        self.domain = None
        if domain is not None:
            lo, hi = (np.asarray(c, dtype=float).reshape(-1) for c in domain)
            if lo.shape != (d,) or hi.shape != (d,) or np.any(hi <= lo):
                raise ValueError(f"domain: (lower, upper) with {d} components each and "
                                 f"upper > lower expected, got {domain!r}")
            self.domain = (lo, hi)

        # -- owned arrays ---------------------------------------------------------------
        self.n_owned = n
        self.x = x.copy()
        self.v = np.ascontiguousarray(v)
        self.a = np.zeros_like(x)
        self.force = np.zeros_like(x)
        self.m = m
        self.h = hh
        self.h0 = hh.copy()
        self.spacing = dp
        self.rho0 = rho.copy()          # initial densities
        self.X = x.copy()               # reference positions (total-Lagrangian)
        self.active = np.ones(n, dtype=bool)
        self.state = material.create_state(n)
        self.state.rho[:] = rho
        self.c = np.zeros(n)            # wave speed, m/s
        self.dedt_visc = np.zeros(n)    # artificial-viscosity heating, W/kg
        self.L = np.zeros((n, 3, 3))    # velocity gradient at the last half step, 1/s
        self.D = np.zeros((n, 3, 3))
        self.W = np.zeros((n, 3, 3))
        self.F = np.tile(np.eye(3), (n, 1, 1))  # deformation gradient (total-Lagrangian)
        self.C = np.tile(np.eye(3), (n, 1, 1))  # gradient correction
        # ghosts: affine images x_g = A x_src + b of owned particles (symmetry planes)
        self._planes: list[tuple[np.ndarray, np.ndarray]] = []
        self._g_src = np.zeros(0, dtype=np.int64)
        self._g_A = np.zeros((0, d, d))
        self._g_b = np.zeros((0, d))
        self._prescribed: list[tuple[np.ndarray, np.ndarray, float | None]] = []
        self._prescribed_specs: list[tuple[Callable, object, float | None]] = []
        self.nlist: NeighbourList | None = None
        self._half = None               # (nlist, threads, half list, chunks): _pair_list
        self._x_build = None
        self._h_build = None
        self.external_work = 0.0
        self.viscous_work = 0.0
        self.step = 0
        self.t = 0.0
        self.timings = dict.fromkeys(_TIMERS, 0.0)
        self.n_builds = 0
        self._initialized = False
        self._check_duplicates()

    # ------------------------------------------------------------------------------------
    # constructors
    # ------------------------------------------------------------------------------------
    @classmethod
    def box(cls, lower, upper, spacing: float, *, material: Material, h_factor: float = 1.3,
            velocity=None, density=None, name: str = "particles", **kwargs) -> ParticleBody:
        """Particles on a Cartesian lattice filling the box ``[lower, upper]``.

        Particles sit at cell centres ``lower + (k + 1/2) dp``; the number per direction is
        ``round((upper - lower)/dp)``. Mass ``m = rho dp^dim``, ``h = h_factor dp``.

        Args:
            lower, upper: box corners, m (length dim, upper > lower).
            spacing: particle spacing ``dp``, m (> 0).
            material: the material.
            h_factor: ``h/dp`` (>= 0.5; 1.2-1.5 usual; default 1.3).
            velocity: initial velocity, m/s (length dim), default at rest.
            density: initial density, kg/m^3 (default ``material.rho0``).
            name: the body's name.
            **kwargs: passed to :class:`ParticleBody`.
        """
        lo = np.atleast_1d(np.asarray(lower, dtype=float))
        hi = np.atleast_1d(np.asarray(upper, dtype=float))
        if lo.shape != hi.shape or lo.ndim != 1 or lo.size not in (1, 2, 3):
            raise ValueError(f"lower, upper: equal lengths 1..3 expected, got {lo} and {hi}")
        if np.any(hi <= lo):
            raise ValueError(f"upper={hi}: must exceed lower={lo} in every direction")
        dp = float(spacing)
        if not (np.isfinite(dp) and dp > 0.0):
            raise ValueError(f"spacing={spacing!r}: must be a finite number > 0")
        if not float(h_factor) >= 0.5:
            raise ValueError(f"h_factor={h_factor!r}: must be >= 0.5 (h >= spacing/2)")
        counts = np.maximum(np.rint((hi - lo) / dp).astype(int), 1)
        axes = [lo[k] + (np.arange(counts[k]) + 0.5) * dp for k in range(lo.size)]
        grid = np.meshgrid(*axes, indexing="ij")
        x = np.stack([g.ravel() for g in grid], axis=1)
        v = None
        if velocity is not None:
            v = np.broadcast_to(np.asarray(velocity, dtype=float), x.shape).copy()
        return cls(x, v, volumes=dp ** lo.size, h=float(h_factor) * dp, spacing=dp,
                   material=material, density=density, name=name, **kwargs)

    @classmethod
    def from_mesh(cls, mesh, *, material: Material, h_factor: float = 1.3, velocity=None,
                  name: str = "particles", **kwargs) -> ParticleBody:
        """One particle per cell of a meshio mesh (or a gmsh ``.msh`` / any meshio file).

        Particles sit at the cell centroids with ``m = rho0 V_cell``; the spacing is
        ``V_cell^(1/dim)`` and ``h = h_factor * spacing``. Only the cells of the highest
        topological dimension are used (lines, triangles, quads, tetrahedra, hexahedra).

        Args:
            mesh: a ``meshio.Mesh`` or a path to a file meshio reads.
            material: the material.
            h_factor: ``h/spacing`` (default 1.3).
            velocity: initial velocity, m/s.
            name: the body's name.
            **kwargs: passed to :class:`ParticleBody`.
        """
        import meshio

        if not isinstance(mesh, meshio.Mesh):
            mesh = meshio.read(str(mesh))
        tdim_of = {"line": 1, "triangle": 2, "quad": 2, "tetra": 3, "hexahedron": 3}
        blocks = [b for b in mesh.cells if b.type in tdim_of]
        if not blocks:
            raise ValueError("mesh: no line, triangle, quad, tetra or hexahedron cells")
        tdim = max(tdim_of[b.type] for b in blocks)
        pts = np.asarray(mesh.points, dtype=float)
        cents, vols = [], []
        for b in blocks:
            if tdim_of[b.type] != tdim:
                continue
            c, vol = _cell_centroids_volumes(pts, np.asarray(b.data), b.type, tdim)
            cents.append(c)
            vols.append(vol)
        x = np.concatenate(cents)[:, :tdim]
        vol = np.concatenate(vols)
        if np.any(vol <= 0.0):
            raise ValueError(f"mesh: {int(np.sum(vol <= 0))} cells of zero volume")
        dp = vol ** (1.0 / tdim)
        v = None
        if velocity is not None:
            v = np.broadcast_to(np.asarray(velocity, dtype=float), x.shape).copy()
        return cls(x, v, volumes=vol, h=float(h_factor) * dp, spacing=dp, material=material,
                   name=name, **kwargs)

    # ------------------------------------------------------------------------------------
    # set-up
    # ------------------------------------------------------------------------------------
    def prescribe_velocity(self, where: Callable[[np.ndarray], np.ndarray], value,
                           until: float | None = None) -> int:
        """Prescribe the velocity of the particles selected by ``where``.

        Args:
            where: a function of the coordinates, shape (3, n) zero-padded as in dolfinx
                (``x[0]`` is x), returning a boolean mask (n,). Evaluated on the initial
                positions: the group is fixed from then on.
            value: velocity, m/s: a scalar (1D) or dim components; a component ``None``
                (or NaN) is left free.
            until: time, s, after which the particles move freely (default: forever).

        Returns:
            The number of particles selected.
        """
        mask = self._mask(where, "where")
        val = np.array([np.nan if c is None else float(c)
                        for c in np.atleast_1d(np.asarray(value, dtype=object))])
        if val.shape != (self.dim,):
            raise ValueError(f"value: {self.dim} components expected, got {val.shape[0]}")
        if until is not None and not float(until) > 0.0:
            raise ValueError(f"until={until!r}: must be > 0 (s)")
        self._prescribed.append((np.flatnonzero(mask), val,
                                 None if until is None else float(until)))
        self._apply_prescribed(self.t)
        return int(mask.sum())

    def symmetry_plane(self, point, normal) -> None:
        """A symmetry (free-slip wall) plane through ``point`` with ``normal`` (m).

        Particles within the kernel support of the plane are mirrored into ghost
        particles (positions and velocities reflected, stress ``R sigma R``); the ghosts
        are rows after the owned particles. Not available with the total-Lagrangian form.
        """
        if self.formulation == "total_lagrangian":
            raise ValueError("symmetry_plane: not available with formulation="
                             "'total_lagrangian' (fix the normal velocity instead)")
        p = np.asarray(point, dtype=float).reshape(-1)
        nrm = np.asarray(normal, dtype=float).reshape(-1)
        if p.shape != (self.dim,) or nrm.shape != (self.dim,):
            raise ValueError(f"point, normal: {self.dim} components each expected")
        ln = np.linalg.norm(nrm)
        if not ln > 0.0:
            raise ValueError("normal: must be non-zero")
        self._planes.append((p, nrm / ln))
        self.nlist = None

    def deactivate(self, where) -> int:
        """Take particles out of every sum (erosion, or particles a user removes).

        Args:
            where: a boolean mask (n,) or a function of the coordinates (3, n) as in
                :meth:`prescribe_velocity`. Inactive particles keep their mass and state
                but feel and exert no forces and do not move.

        Returns:
            The number of particles deactivated now.
        """
        mask = self._mask(where, "where") if callable(where) else np.asarray(where, bool)
        if mask.shape != (self.n_owned,):
            raise ValueError(f"where: a mask of shape ({self.n_owned},) expected")
        new = int(np.sum(mask & self.active))
        self.active &= ~mask
        self.nlist = None          # rebuilt without them
        return new

    def _mask(self, where, argname) -> np.ndarray:
        x3 = np.zeros((3, self.n_owned))
        x3[: self.dim] = self.x.T
        mask = np.asarray(where(x3), dtype=bool).reshape(-1)
        if mask.shape != (self.n_owned,):
            raise ValueError(f"{argname}: must return a boolean mask of shape "
                             f"({self.n_owned},), got {mask.shape}")
        return mask

    def _check_duplicates(self) -> None:
        nl = neighbours(self.x, self.spacing, support=1e-3)
        cnt = nl.counts()
        if np.any(cnt > 1):
            i = int(np.flatnonzero(cnt > 1)[0])
            j = next(int(k) for k in nl.row(i) if k != i)
            raise ValueError(f"positions: particles {i} and {j} overlap (distance "
                             f"{np.linalg.norm(self.x[i] - self.x[j]):.3e} m < 1e-3 spacing); "
                             "remove duplicate particles")

    def initialize(self, t: float) -> None:
        """Checks and set-up before the first step (the Simulation calls it)."""
        if self._initialized:
            return
        self.t = float(t)
        if self.domain is not None:
            self._check_domain(0, t, error=ValueError)
        self.c[:] = self.material.wave_speed(self.state)
        if self.formulation == "total_lagrangian":
            self.X = self.x.copy()
            self._build_tl_list()
            if self.corrected:
                K.correction_matrices(self.X, self.m, self.rho0, self.h0, self.nlist.offsets,
                                      self.nlist.indices, self.n_owned, self.dim, self._kind,
                                      self._hrule, self.C)
        self._apply_prescribed(t)
        self._initialized = True

    # ------------------------------------------------------------------------------------
    # ghosts and neighbour lists
    # ------------------------------------------------------------------------------------
    @property
    def n_ghosts(self) -> int:
        """Number of ghost rows (symmetry mirrors) after the owned particles."""
        return int(self._g_src.size)

    def _build_ghosts(self) -> None:
        d = self.dim
        src = np.zeros(0, dtype=np.int64)
        A = np.zeros((0, d, d))
        b = np.zeros((0, d))
        band = 2.0 * (1.0 + self.skin) * float(self.h.max()) * 1.0001
        for p, nrm in self._planes:
            R = np.eye(d) - 2.0 * np.outer(nrm, nrm)
            off = (np.eye(d) - R) @ p
            # candidates: owned particles and the ghosts made so far
            xs_own = self.x
            xs_g = np.einsum("gij,gj->gi", A, self.x[src]) + b if src.size else np.zeros((0, d))
            dist_o = np.abs((xs_own - p) @ nrm)
            dist_g = np.abs((xs_g - p) @ nrm)
            so = np.flatnonzero(dist_o < band)
            sg = np.flatnonzero(dist_g < band)
            new_src = np.concatenate([so, src[sg]])
            new_A = np.concatenate([np.broadcast_to(R, (so.size, d, d)),
                                    np.einsum("ij,gjk->gik", R, A[sg])])
            new_b = np.concatenate([np.broadcast_to(off, (so.size, d)),
                                    b[sg] @ R.T + off])
            src = np.concatenate([src, new_src])
            A = np.concatenate([A, new_A])
            b = np.concatenate([b, new_b])
        self._g_src, self._g_A, self._g_b = src, np.ascontiguousarray(A), np.ascontiguousarray(b)

    def _ghost_vectors(self, u: np.ndarray, affine: bool) -> np.ndarray:
        g = np.einsum("gij,gj->gi", self._g_A, u[self._g_src])
        return g + self._g_b if affine else g

    def _ghost_tensors(self, T: np.ndarray) -> np.ndarray:
        """``A T A^T`` of 3x3 tensors of the sources (A padded to 3x3)."""
        ng = self._g_src.size
        A3 = np.tile(np.eye(3), (ng, 1, 1))
        A3[:, : self.dim, : self.dim] = self._g_A
        return np.einsum("gij,gjk,glk->gil", A3, T[self._g_src], A3)

    def _all(self, x=None, v=None):
        """Arrays of owned + ghost rows at positions ``x`` (default the current ones)."""
        x = self.x if x is None else x
        v = self.v if v is None else v
        if self._g_src.size == 0:
            return x, v, self.m, self.state.rho, self.h, self.c
        s = self._g_src
        xa = np.concatenate([x, self._ghost_vectors(x, True)])
        va = np.concatenate([v, self._ghost_vectors(v, False)])
        return (xa, va, np.concatenate([self.m, self.m[s]]),
                np.concatenate([self.state.rho, self.state.rho[s]]),
                np.concatenate([self.h, self.h[s]]), np.concatenate([self.c, self.c[s]]))

    def _all_stress(self) -> np.ndarray:
        if self._g_src.size == 0:
            return self.state.stress
        g = np.empty((self._g_src.size, 6))
        K.ghost_stress(self.state.stress, self._g_src, self._g_A, self.dim, g)
        return np.concatenate([self.state.stress, g])

    def _all_C(self) -> np.ndarray:
        if self._g_src.size == 0:
            return self.C
        return np.concatenate([self.C, self._ghost_tensors(self.C)])

    def _filter_active(self, nl: NeighbourList) -> NeighbourList:
        if self.active.all():
            return nl
        act = np.concatenate([self.active, self.active[self._g_src]])
        i, j = nl.pairs()
        keep = act[i] & act[j]
        cnt = np.bincount(i[keep], minlength=self.n_owned)
        return NeighbourList(np.concatenate([[0], np.cumsum(cnt)]).astype(np.int64),
                             np.ascontiguousarray(j[keep]))

    def _build_tl_list(self) -> None:
        """The fixed reference-configuration list of the total-Lagrangian form."""
        nl = neighbours(self.X, self.h0, support=2.0, h_rule=self.h_rule, sort=False)
        self.nlist = self._filter_active(nl)
        self.n_builds += 1

    def _pairs_once(self) -> bool:
        """Evaluate every pair once and add it to both particles (per-thread buffers
        reduced afterwards) unless the corrected gradient is on or ``pair_mode`` is
        ``"gather"`` (each pair evaluated from both sides, each row written by one
        thread)."""
        return not self.corrected and self.pair_mode != "gather"

    def _pair_list(self):
        """The half list (``j > i``) of the current neighbour list and the row bounds of
        one chunk of about equal pair work per Numba thread: the input of the pair-once
        loops (built once per neighbour list)."""
        nl, nt = self.nlist, numba.get_num_threads()
        if self._half is None or self._half[0] is not nl or self._half[1] != nt:
            ho, hi = K.half_list(nl.offsets, nl.indices)
            self._half = (nl, nt, ho, hi, K.pair_chunks(ho, hi, self.n_owned, nt))
        return self._half[2:]

    def _ensure_neighbours(self, x: np.ndarray) -> None:
        """Build the Verlet neighbour list at ``x`` unless the last one is still valid."""
        if self.formulation == "total_lagrangian":
            if self.nlist is None:
                self._build_tl_list()
            return
        if self.nlist is not None:
            # valid while every particle moved less than skin/2 of its h at the build and
            # no h grew by more than skin/2: then every pair within 2 h_ij now was within
            # 2 h_ij (1 + skin) at the build
            if K.verlet_valid(x, self._x_build, self.h, self._h_build, self.skin):
                return
        self._check_state_finite(x, "position")
        t0 = time.perf_counter()
        self._x_build = x.copy()
        self._h_build = self.h.copy()
        saved = self.x
        self.x = x
        self._build_ghosts()
        self.x = saved
        xa, _, _, _, ha, _ = self._all(x)
        nl = neighbours(xa[: self.n_owned], ha[: self.n_owned], xa, ha,
                        support=2.0 * (1.0 + self.skin), h_rule=self.h_rule, sort=False)
        self.nlist = self._filter_active(nl)
        self.n_builds += 1
        self.timings["neighbours"] += time.perf_counter() - t0

    # ------------------------------------------------------------------------------------
    # the body protocol
    # ------------------------------------------------------------------------------------
    def update_state(self, dt: float) -> None:
        """Kinematics over the last half step and the material update.

        Velocity gradient (Eq. 2.152) at ``x^(n-1/2) = x^n - dt/2 v^(n-1/2)``, density
        ``rho^n`` (continuity, Eq. 2.114, or summation at ``x^n``, Eq. 2.113), and the
        material's stress update over ``dt`` (s; 0 on the first step, which only evaluates
        the initial stress).
        """
        self.initialize(self.t)
        t0 = time.perf_counter()
        nb0 = self.timings["neighbours"]
        dt = float(dt)
        n, d = self.n_owned, self.dim
        if self.formulation == "total_lagrangian":
            self._ensure_neighbours(self.x)
            nl = self.nlist
            V0 = self.m / self.rho0
            x_half = self.x - 0.5 * dt * self.v
            Fh = np.empty((n, 3, 3))
            Fdot = np.empty((n, 3, 3))
            args = (nl.offsets, nl.indices, n, d, self._kind, self._hrule, self.corrected,
                    self.C)
            K.tl_gradient_tensor(self.X, x_half, V0, self.h0, *args, Fh, True)
            K.tl_gradient_tensor(self.X, self.v, V0, self.h0, *args, Fdot, False)
            K.tl_gradient_tensor(self.X, self.x, V0, self.h0, *args, self.F, True)
            if not self.active.all():
                Fh[~self.active] = np.eye(3)
                self.F[~self.active] = np.eye(3)
            K.tl_velocity_gradient(Fh, Fdot, n, self.L)
            J = np.linalg.det(self.F)
            self._check_state_finite(J, "det F")
            if np.any(J <= 0.0):
                i = int(np.flatnonzero(J <= 0.0)[0])
                raise SimulationError(f"body {self.name!r}: particle {i} has det F = "
                                          f"{J[i]:.3e} <= 0 at step {self.step}, "
                                          f"t = {self.t:.6e} s")
            self.state.rho[:] = self.rho0 / J
        else:
            x_half = self.x
            if dt > 0.0:
                x_half = np.empty_like(self.x)
                K.half_step_positions(self.x, self.v, dt, x_half)
            self._ensure_neighbours(x_half)
            nl = self.nlist
            xa, va, ma, ra, ha, _ = self._all(x_half)
            if self.corrected:
                K.correction_matrices(xa, ma, ra, ha, nl.offsets, nl.indices, n, d,
                                      self._kind, self._hrule, self.C)
            drho = np.empty(n)
            if self._pairs_once():
                ho, hi, bounds = self._pair_list()
                K.strain_rate_pairs(xa, va, ma, ra, ha, ho, hi, n, d, self._kind,
                                    self._hrule, bounds.size - 1, self.L, drho, self.D,
                                    self.W, bounds)
            else:
                K.strain_rate(xa, va, ma, ra, ha, nl.offsets, nl.indices, n, d, self._kind,
                              self._hrule, self.corrected, self.C, self.L, drho)
            if self.density_method == "continuity":
                K.add_scaled(self.state.rho, drho, dt, n)
            else:
                self._ensure_neighbours(self.x)
                nl = self.nlist
                xa, _, ma, ra, ha, _ = self._all()
                rho_new = np.empty(n)
                K.summation_density(xa, ma, ra, ha, nl.offsets, nl.indices, n, d, self._kind,
                                    self._hrule, self.shepard, rho_new)
                self.state.rho[:] = rho_new
            self._check_state_finite(self.state.rho, "density")
            i = int(K.first_nonpositive(self.state.rho))
            if i >= 0:
                raise SimulationError(f"body {self.name!r}: particle {i} has density "
                                          f"{self.state.rho[i]:.3e} <= 0 at step "
                                          f"{self.step}, t = {self.t:.6e} s")
            if self.variable_h:
                self.h[:] = self.h0 * (self.rho0 / self.state.rho) ** (1.0 / d)
        split_done = self.formulation == "updated" and self._pairs_once()
        if not self.active.all():
            self.L[~self.active] = 0.0
            split_done = False
        if not split_done:
            K.split_velocity_gradient(self.L, n, self.D, self.W)
        self.c[:] = self.material.update(self.state, self.D, self.W, dt)
        self._check_state_finite(self.state.stress, "stress")
        # the neighbour search inside this call is counted apart
        self.timings["density"] += (time.perf_counter() - t0
                                    - (self.timings["neighbours"] - nb0))

    def compute_forces(self, t: float) -> None:
        """Internal (Eq. 2.144 or 8.18, with artificial viscosity) plus gravity forces at
        ``x^n``, N, into :attr:`force` (owned rows)."""
        n, d = self.n_owned, self.dim
        if self.formulation == "total_lagrangian":
            self._ensure_neighbours(self.x)
            t0 = time.perf_counter()
            nl = self.nlist
            P = np.empty((n, 3, 3))
            J = np.empty(n)
            K.tl_nominal_stress(self.F, self.state.stress, n, P, J)
            K.tl_momentum(self.X, self.x, self.v, self.m, self.rho0, self.h0, self.state.rho,
                          self.c, P, nl.offsets, nl.indices, n, d, self._kind, self._hrule,
                          self.alpha, self.beta, self.corrected, self.C, self.force,
                          self.dedt_visc)
        else:
            self._ensure_neighbours(self.x)
            t0 = time.perf_counter()
            nl = self.nlist
            xa, va, ma, ra, ha, ca = self._all()
            Ca = self.C
            if self.corrected:
                K.correction_matrices(xa, ma, ra, ha, nl.offsets, nl.indices, n, d,
                                      self._kind, self._hrule, self.C)
                Ca = self._all_C()
            if self._pairs_once():
                ho, hi, bounds = self._pair_list()
                K.momentum_pairs(xa, va, ma, ra, ha, ca, self._all_stress(), ho, hi, n, d,
                                 self._kind, self._hrule, self.alpha, self.beta,
                                 bounds.size - 1, self.force, self.dedt_visc, bounds)
            else:
                K.momentum(xa, va, ma, ra, ha, ca, self._all_stress(), nl.offsets,
                           nl.indices, n, d, self._kind, self._hrule, self.alpha, self.beta,
                           self.corrected, Ca, self.force, self.dedt_visc)
        if np.any(self.gravity):
            K.add_body_force(self.force, self.m, self.gravity, n)
        if not self.active.all():
            self.force[~self.active] = 0.0
            self.dedt_visc[~self.active] = 0.0
        self.timings["forces"] += time.perf_counter() - t0

    def critical_dt(self) -> float:
        """``min_i courant h_i/(c_i + |v_i|)`` (and ``0.25 sqrt(h/|a|)``), s, before the
        Simulation's ``dt_scale`` (collective MIN over ``comm``)."""
        dt = K.critical_dt(self.h, self.c, self.v, self.a, self.n_owned, self.dim, self.courant)
        return self.comm.allreduce(float(dt), op=MPI.MIN)

    def advance(self, dt_n: float, dt_next: float, t: float) -> None:
        """``a = f/m``, ``v^(n+1/2) = v^(n-1/2) + dt_n a``, prescribed velocities, XSPH and
        ``x^(n+1) = x^n + dt_next v^(n+1/2)`` (theory.md section 3, steps 5-8)."""
        t0 = time.perf_counter()
        n = self.n_owned
        if self.damping > 0.0 and (self.damping_until is None or t < self.damping_until):
            self.a[:] = self.force / self.m[:, None]
            # semi-implicit damping: v <- (v + dt a) / (1 + dt c_d)
            v_old = self.v.copy()
            self.v += dt_n * self.a
            self.v /= 1.0 + dt_n * self.damping
            self.damping_work += float(np.sum(self.m[:, None] * (
                0.5 * (v_old + self.v) * (v_old + dt_n * self.a - self.v))))
        else:
            K.kick(self.force, self.m, self.a, self.v, dt_n, n)
        self.t = float(t) + dt_next
        self._apply_prescribed(t + 0.5 * dt_next)
        if not self.active.all():
            self.v[~self.active] = 0.0
        vx = self.v
        if self.xsph > 0.0 and self.formulation == "updated":
            nl = self.nlist
            xa, va, ma, ra, ha, _ = self._all()
            dv = np.empty_like(self.v)
            K.xsph(xa, va, ma, ra, ha, nl.offsets, nl.indices, self.n_owned, self.dim,
                   self._kind, self._hrule, self.xsph, dv)
            vx = self.v + dv
        self.external_work += float(K.drift(self.x, vx, self.m, self.gravity, dt_next, n))
        self.viscous_work += float(K.heat(self.state.e, self.dedt_visc, self.m, dt_n, n))
        self.step += 1
        self.timings["integration"] += time.perf_counter() - t0

    def energies(self) -> dict[str, float]:
        """Energies, J: ``kinetic`` (with ``v^(n+1/2)``), ``internal`` (``sum m e``,
        including the artificial-viscosity heat), ``external_work`` (gravity),
        ``viscous_work`` (the heat made by the artificial viscosity, part of internal),
        ``damping_work`` (the energy removed by the velocity damping, if any)."""
        return {"kinetic": 0.5 * float(np.sum(self.m[:, None] * self.v ** 2)),
                "internal": float(np.dot(self.m, self.state.e)),
                "external_work": self.external_work,
                "viscous_work": self.viscous_work,
                "damping_work": self.damping_work}

    def check_forces(self, step: int, t: float) -> None:
        """Raise SimulationError for a non-finite force or a particle outside the domain."""
        i = int(K.first_nonfinite(self.force))
        if i >= 0:
            raise SimulationError(f"body {self.name!r}: particle {i} has a non-finite "
                                      f"force {self.force[i]} at step {step}, t = {t:.6e} s")
        if self.domain is not None:
            self._check_domain(step, t)

    def _check_domain(self, step, t, error=None) -> None:
        lo, hi = self.domain
        out = np.any((self.x < lo) | (self.x > hi), axis=1)
        if out.any():
            i = int(np.flatnonzero(out)[0])
            err = error or SimulationError
            raise err(f"body {self.name!r}: particle {i} at {self.x[i]} left the domain "
                      f"[{lo}, {hi}] at step {step}, t = {t:.6e} s")

    def _check_state_finite(self, a, what) -> None:
        i = int(K.first_nonfinite(np.ascontiguousarray(a)))
        if i >= 0:
            raise SimulationError(f"body {self.name!r}: particle {i} has a non-finite "
                                      f"{what} at step {self.step}, t = {self.t:.6e} s")

    def _apply_prescribed(self, t: float) -> None:
        for idx, val, until in self._prescribed:
            if until is not None and t > until:
                continue
            if np.isnan(val).all():
                continue
            K.prescribe_rows(self.v, idx, val)

    # ------------------------------------------------------------------------------------
    # convenience
    # ------------------------------------------------------------------------------------
    @property
    def positions(self) -> np.ndarray:
        """Owned positions, m, (n, dim) (a view)."""
        return self.x

    @property
    def velocities(self) -> np.ndarray:
        """Owned velocities ``v^(n+1/2)``, m/s, (n, dim) (a view)."""
        return self.v

    @property
    def density(self) -> np.ndarray:
        """Densities, kg/m^3 (n,) (a view of the material state)."""
        return self.state.rho

    @property
    def volumes(self) -> np.ndarray:
        """Current volumes ``m/rho``, m^dim."""
        return self.m / self.state.rho

    @property
    def pressure(self) -> np.ndarray:
        """Pressure ``-tr(sigma)/3``, Pa."""
        return self.state.pressure

    @property
    def stress(self) -> np.ndarray:
        """Cauchy stress, Voigt (xx, yy, zz, xy, yz, zx), Pa, (n, 6) (a view)."""
        return self.state.stress

    @property
    def e(self) -> np.ndarray:
        """Specific internal energy, J/kg, (n,) (a view)."""
        return self.state.e

    def momentum(self) -> np.ndarray:
        """Total linear momentum ``sum m v``, kg m/s."""
        return (self.m[:, None] * self.v).sum(axis=0)

    def __len__(self) -> int:
        return self.n_owned

    def __repr__(self) -> str:
        return (f"ParticleBody(name={self.name!r}, n={self.n_owned}, dim={self.dim}, "
                f"material={self.material!r}, formulation={self.formulation!r})")


def _cell_centroids_volumes(pts, cells, ctype, tdim):
    """Centroids and volumes of meshio cells (simplices split for quads and hexahedra)."""
    if ctype == "line" or ctype == "triangle":
        simp = [cells]
    elif ctype == "quad":
        simp = [cells[:, [0, 1, 2]], cells[:, [0, 2, 3]]]
    elif ctype == "tetra":
        simp = [cells]
    else:  # hexahedron, VTK ordering: six tetrahedra around the diagonal 0-6
        simp = [cells[:, s] for s in ([0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6],
                                      [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6])]
    total = np.zeros(cells.shape[0])
    cent = np.zeros((cells.shape[0], pts.shape[1]))
    for s in simp:
        p = pts[s]                       # (nc, tdim+1, gdim)
        e = p[:, 1:, :] - p[:, :1, :]    # edge vectors (nc, tdim, gdim)
        gram = np.einsum("cig,cjg->cij", e, e)
        vol = np.sqrt(np.abs(np.linalg.det(gram))) / {1: 1.0, 2: 2.0, 3: 6.0}[tdim]
        total += vol
        cent += vol[:, None] * p.mean(axis=1)
    return cent / np.where(total > 0, total, 1.0)[:, None], total
