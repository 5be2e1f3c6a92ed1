"""Bodies as sets of contact points: particles, and FE boundary vertices as particles.

The contact operator asks every body for positions, velocities, volumes, masses,
spacings and smoothing lengths of its contact points and adds forces into the body's own
force array; it never reaches further into a body (thesis ch. 4.4: FE vertices take part
as particles in the contact sums only).
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

__all__ = ["contact_points"]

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
    """All owned particles of a particle body as contact points (replicated on every
    rank: ``distributed = False``)."""

    distributed = False

    def __init__(self, body):
        self.body = body
        self.dim = body.dim
        self.n = body.n_owned
        self.spacing = np.broadcast_to(np.asarray(body.spacing, dtype=float), (self.n,)).copy()

    def arrays(self):
        b = self.body
        n = self.n
        return (b.x[:n], b.v[:n], b.m[:n] / b.state.rho[:n], b.m[:n], self.spacing, b.h[:n])

    def add_forces(self, f) -> None:
        self.body.force[: self.n] += f


class FEVertexPoints:
    """The owned boundary vertices of an FE body as contact points (``distributed``: each
    rank holds its own). Volume ``m_i / rho0`` from the lumped mass, spacing the mean
    length of the edges at the vertex, smoothing length = spacing."""

    distributed = True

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

    def arrays(self):
        b = self.body
        g = self.dim
        nodes = self.nodes
        x = b._X0_nodes[nodes, :g] + b.u.x.array.reshape(-1, g)[nodes]
        v = b.v.x.array.reshape(-1, g)[nodes]
        m = b.mass.x.array.reshape(-1, g)[nodes, 0]
        return x, v, m / b.material.rho0, m, self.spacing, self.h

    def add_forces(self, f) -> None:
        g = self.dim
        fb = self.body.force.x.array.reshape(-1, g)
        fb[self.nodes] += f


def contact_points(body):
    """The contact points of a body (particle body or FE body)."""
    if hasattr(body, "V") and hasattr(body, "mesh"):
        return FEVertexPoints(body)
    if hasattr(body, "n_owned") and hasattr(body, "force"):
        return ParticlePoints(body)
    raise TypeError(f"body {getattr(body, 'name', body)!r}: not a particle or FE body")
