"""Bodies as sets of contact points: particles, and FE boundary vertices as particles.

The contact operator asks every body for positions, velocities, volumes, masses,
spacings and smoothing lengths of its contact points and adds forces into the body's own
force array; it never reaches further into a body (thesis ch. 4.4: FE vertices take part
as particles in the contact sums only).
"""

from __future__ import annotations

import logging

import numpy as np
from mpi4py import MPI

__all__ = ["contact_points"]

log = logging.getLogger("fenics_sph")

# local vertex pairs of the edges of each cell type (dolfinx vertex numbering)
_EDGES = {
    "interval": [(0, 1)],
    "triangle": [(0, 1), (1, 2), (0, 2)],
    "quadrilateral": [(0, 1), (0, 2), (1, 3), (2, 3)],
    "tetrahedron": [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)],
    "hexahedron": [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7),
                   (0, 4), (1, 5), (2, 6), (3, 7)],
}


class ParticlePoints:
    """The owned particles of a particle body (or a :class:`RigidBody`) as contact points.

    A replicated body (``body.distributed`` False or absent) holds all its particles on
    every rank; a distributed one holds its owned particles in rows ``[:n_owned]``, with
    global ids ``body.gid`` and a ``body.layout_version`` that changes when particles
    migrate (inside ``update_state`` only). Everything is read from the body at each call,
    so the rows may change between steps.
    """

    #: the contact handles particle bodies distributed over the ranks
    supports_distributed = True

    def __init__(self, body):
        self.body = body
        self.dim = body.dim

    @property
    def distributed(self) -> bool:
        return bool(getattr(self.body, "distributed", False))

    @property
    def n(self) -> int:
        return int(self.body.n_owned)

    @property
    def layout_version(self) -> int:
        return int(getattr(self.body, "layout_version", 0))

    def gid(self) -> np.ndarray:
        """Global ids of the local points (the row index of a replicated body)."""
        if self.distributed:
            return np.asarray(self.body.gid[: self.n], dtype=np.int64)
        return np.arange(self.n, dtype=np.int64)

    def arrays(self):
        b = self.body
        n = self.n
        sp = np.asarray(b.spacing, dtype=float)
        sp = sp[:n] if sp.ndim else np.full(n, float(sp))
        return (b.x[:n], b.v[:n], b.m[:n] / b.state.rho[:n], b.m[:n], sp, b.h[:n])

    def add_forces(self, f) -> None:
        self.body.force[: self.n] += f


class FEVertexPoints:
    """The owned boundary vertices of an FE body as contact points (``distributed``: each
    rank holds its own; a vertex shared with other ranks is a point only where its dof is
    owned, so its contact force goes straight into the owned force entry and no reverse
    scatter is needed). Volume ``m_i / rho0`` from the lumped mass, spacing the mean
    length of the edges at the vertex, smoothing length = spacing."""

    distributed = True
    layout_version = 0

    def __init__(self, body):
        import dolfinx.mesh

        from fenics_sph import _compat

        self.body = body
        mesh = body.mesh
        self.dim = body.gdim
        tdim = mesh.topology.dim
        mesh.topology.create_connectivity(tdim - 1, tdim)
        facets = dolfinx.mesh.locate_entities_boundary(
            mesh, tdim - 1, lambda x: np.full(x.shape[1], True))
        mesh.topology.create_connectivity(tdim - 1, 0)
        f2v = mesh.topology.connectivity(tdim - 1, 0)
        # every facet of a mesh has the same number of vertices: a 2D view of the links
        nf = mesh.topology.index_map(tdim - 1)
        f2v_arr = np.asarray(f2v.array).reshape(nf.size_local + nf.num_ghosts, -1)
        verts = np.unique(f2v_arr[facets])
        # vertex -> P1 node through the cells (P1 and vertex numbering differ in parallel)
        mesh.topology.create_connectivity(tdim, 0)
        c2v = mesh.topology.connectivity(tdim, 0)
        ncells = mesh.topology.index_map(tdim).size_local + mesh.topology.index_map(
            tdim).num_ghosts
        cv = np.asarray(c2v.array, dtype=np.int64).reshape(ncells, -1)
        cd = _compat.dofmap_list(body.V)
        node_of_vertex = np.full(mesh.topology.index_map(0).size_local
                                 + mesh.topology.index_map(0).num_ghosts, -1, dtype=np.int64)
        node_of_vertex[cv.ravel()] = cd.ravel()
        nodes = node_of_vertex[verts]
        nodes = np.unique(nodes[(nodes >= 0) & (nodes < body._n_owned_nodes)])
        if body.comm.allreduce(len(nodes), op=MPI.SUM) == 0:
            raise ValueError(f"body {body.name!r}: an FE body in contact needs a boundary")
        self.nodes = nodes
        self.n = len(nodes)
        self._gid = np.asarray(body.V.dofmap.index_map.local_to_global(
            nodes.astype(np.int32)), dtype=np.int64)
        # spacing: mean length of the edges at each node (reference configuration)
        X = body._X0_nodes[:, : self.dim]
        edges = np.array(_EDGES[body.cell_type])
        a = cd[:, edges[:, 0]].ravel()
        b = cd[:, edges[:, 1]].ravel()
        length = np.linalg.norm(X[a] - X[b], axis=1)
        tot = np.zeros(X.shape[0])
        cnt = np.zeros(X.shape[0])
        np.add.at(tot, a, length)
        np.add.at(tot, b, length)
        np.add.at(cnt, a, 1.0)
        np.add.at(cnt, b, 1.0)
        self.spacing = tot[nodes] / cnt[nodes]
        self.h = self.spacing.copy()

        # mirror images across the body's symmetry planes (see mirror()); none until set
        self._n_real = self.n
        self._img_src = np.zeros(0, dtype=np.int64)
        self._img_R = np.zeros((0, self.dim, self.dim))
        self._img_b = np.zeros((0, self.dim))

    def mirror(self, reach: float) -> int:
        """Add mirror images of the points within ``reach`` (m) of the body's symmetry
        planes (``ExplicitBody.symmetry_plane``), also of images across the other planes
        (corners), so that a symmetric model's contact sees the mirrored half: a point on
        a plane carries half a vertex's lumped mass, and with its image the pair force is
        that of the whole vertex; the force on an image is reflected back onto its source
        vertex. Images keep their source's volume, spacing and smoothing length.

        The plane's position is the mean of ``X . n`` over its nodes (a flat plane). The
        images are chosen once, from the reference configuration, among the points within
        ``reach`` (the contact passes 1.5 x the largest pair reach). The model must be
        symmetric: the other bodies in contact need the same planes (particle bodies:
        ``symmetry_plane``). A plane whose nodes are not coplanar (one marker for two
        walls) gets no images; the contact mirrors an FE body only when its partners are
        particle or rigid bodies (two mirrored FE bodies would count the pairs across a
        plane twice). In ``ContactPotential.resultants`` only the components along
        the planes are the cut model's; the normal ones include the mirrored half.
        Collective. Returns the number of local images.
        """
        b = self.body
        g = self.dim
        planes = [bc for bc in getattr(b, "_bcs", []) if bc.kind == "symmetry"]
        if not planes or self.n != self._n_real:
            return int(self.n - self._n_real)
        X = b._X0_nodes[self.nodes, :g]
        src = np.zeros(0, dtype=np.int64)
        R_all = np.zeros((0, g, g))
        b_all = np.zeros((0, g))
        for bc in planes:
            nrm = np.asarray(bc.normal, dtype=float)[:g]
            on = b._X0_nodes[np.asarray(bc.nodes, dtype=np.int64), :g] @ nrm
            tot = b.comm.allreduce(np.array([on.sum(), float(on.size)]), op=MPI.SUM)
            lo = b.comm.allreduce(float(on.min()) if on.size else np.inf, op=MPI.MIN)
            hi = b.comm.allreduce(float(on.max()) if on.size else -np.inf, op=MPI.MAX)
            if tot[1] == 0.0:
                continue
            if hi - lo > 1e-9 * max(float(np.ptp(b._X0_nodes[:, :g])), 1e-300):
                # the marker holds more than one plane (e.g. two parallel walls): no
                # images for it (the points keep their own volumes, as before)
                log.warning("body %r: a symmetry plane's nodes are not coplanar "
                            "(X.n from %.3e to %.3e m); its contact points get no mirror "
                            "images", b.name, lo, hi)
                continue
            c = tot[0] / tot[1]
            R = np.eye(g) - 2.0 * np.outer(nrm, nrm)
            off = 2.0 * c * nrm
            X_img = np.einsum("kij,kj->ki", R_all, X[src]) + b_all if src.size else X[:0]
            near_real = np.flatnonzero(np.abs(X @ nrm - c) < reach)
            near_img = np.flatnonzero(np.abs(X_img @ nrm - c) < reach)
            src = np.concatenate([src, near_real, src[near_img]])
            R_all = np.concatenate([R_all, np.broadcast_to(R, (near_real.size, g, g)),
                                    np.einsum("ij,kjl->kil", R, R_all[near_img])])
            b_all = np.concatenate([b_all, np.broadcast_to(off, (near_real.size, g)),
                                    b_all[near_img] @ R.T + off])
        self._img_src = src
        self._img_R = np.ascontiguousarray(R_all)
        self._img_b = np.ascontiguousarray(b_all)
        n_real = self._n_real
        self.n = n_real + src.size
        # unique negative ids for the images, apart per rank (the FE layout never changes)
        ids = -1 - np.arange(src.size, dtype=np.int64) - (np.int64(b.comm.rank) << 40)
        self._gid = np.concatenate([self._gid[:n_real], ids])
        self.spacing = np.concatenate([self.spacing[:n_real], self.spacing[src]])
        self.h = np.concatenate([self.h[:n_real], self.h[src]])
        return int(src.size)

    def gid(self) -> np.ndarray:
        """Global node indices of the local points (images: unique negative ids)."""
        return self._gid

    def arrays(self):
        b = self.body
        g = self.dim
        nodes = self.nodes
        x = b._X0_nodes[nodes, :g] + b.u.x.array.reshape(-1, g)[nodes]
        v = b.v.x.array.reshape(-1, g)[nodes]
        m = b.mass.x.array.reshape(-1, g)[nodes, 0]
        if self._img_src.size:
            s = self._img_src
            x = np.concatenate([x, np.einsum("kij,kj->ki", self._img_R, x[s]) + self._img_b])
            v = np.concatenate([v, np.einsum("kij,kj->ki", self._img_R, v[s])])
            m = np.concatenate([m, m[s]])
        return x, v, m / b.material.rho0, m, self.spacing, self.h

    def add_forces(self, f) -> None:
        g = self.dim
        fb = self.body.force.x.array.reshape(-1, g)
        n_real = self._n_real
        fb[self.nodes] += f[:n_real]
        if self._img_src.size:
            # the force on an image, reflected, acts on its source vertex
            folded = np.zeros((n_real, g))
            np.add.at(folded, self._img_src,
                      np.einsum("kji,kj->ki", self._img_R, f[n_real:]))
            fb[self.nodes] += folded


def contact_points(body):
    """The contact points of a body (particle body or FE body)."""
    if hasattr(body, "V") and hasattr(body, "mesh"):
        return FEVertexPoints(body)
    if hasattr(body, "n_owned") and hasattr(body, "force"):
        return ParticlePoints(body)
    raise TypeError(f"body {getattr(body, 'name', body)!r}: not a particle or FE body")
