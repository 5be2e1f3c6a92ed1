"""Check the dolfinx spellings that fenics_sph/_compat.py relies on, on the dolfinx at hand.

Run in the dolfinx 0.9 chroot (see docs/ci.md):

    chroot /var/cache/fenics_sph/trixie /opt/venv/bin/python /src/.ci/dolfinx_api_check.py
    chroot ... mpirun -n 2 --oversubscribe /opt/venv/bin/python /src/.ci/dolfinx_api_check.py

Prints one line per check: OK/FAIL, the spelling, and what it returned. Exits 1 if any
check failed. Not part of the test suite: a record of what was verified, and a quick probe
for a new dolfinx version.
"""

import importlib
import os
import sys
import tempfile
import traceback

import numpy as np
from mpi4py import MPI

import basix
import basix.ufl
import dolfinx
import ufl
from dolfinx import fem, la
from dolfinx import mesh as dmesh

comm = MPI.COMM_WORLD
rank = comm.rank
results = []


def check(name):
    def deco(fn):
        try:
            out = fn()
            results.append((True, name, out))
        except Exception as e:  # noqa: BLE001
            tb = traceback.format_exc(limit=3)
            results.append((False, name, f"{type(e).__name__}: {e}\n{tb}"))
        return fn

    return deco


mesh = dmesh.create_box(
    comm, [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], [2, 2, 2], cell_type=dmesh.CellType.tetrahedron
)
tdim = mesh.topology.dim
gdim = mesh.geometry.dim


@check('create_box(comm, [[0,0,0],[1,1,1]], [2,2,2], cell_type=CellType.hexahedron)')
def _():
    m = dmesh.create_box(
        comm, [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], [2, 2, 2], cell_type=dmesh.CellType.hexahedron
    )
    im = m.topology.index_map(3)
    return f"cells local={im.size_local} global={im.size_global}, basix_cell={m.basix_cell()}"


@check('fem.functionspace(mesh, ("Lagrange", 1, (3,)))')
def _():
    V = fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    return (
        f"value_shape={V.value_shape if hasattr(V, 'value_shape') else V.element.value_shape}, "
        f"bs={V.dofmap.index_map_bs}, ndofs_local={V.dofmap.index_map.size_local}"
    )


V = fem.functionspace(mesh, ("Lagrange", 1, (3,)))


@check('basix.ufl.quadrature_element(mesh.basix_cell(), value_shape=(3, 3), scheme="default", degree=2)')
def _():
    qe = basix.ufl.quadrature_element(
        mesh.basix_cell(), value_shape=(3, 3), scheme="default", degree=2
    )
    Q = fem.functionspace(mesh, qe)
    pts = Q.element.interpolation_points()
    nc = mesh.topology.index_map(tdim).size_local + mesh.topology.index_map(tdim).num_ghosts
    return (
        f"Q bs={Q.dofmap.index_map_bs}, points/cell={pts.shape[0]}, "
        f"Function array {fem.Function(Q).x.array.shape} (= ncells_incl_ghosts {nc} * npts * 9)"
    )


@check("fem.Expression(ufl.grad(v), points).eval(mesh, cells)")
def _():
    qe = basix.ufl.quadrature_element(
        mesh.basix_cell(), value_shape=(3, 3), scheme="default", degree=2
    )
    Q = fem.functionspace(mesh, qe)
    pts = Q.element.interpolation_points()
    v = fem.Function(V)
    v.interpolate(lambda x: np.vstack([x[0], 2 * x[1], 3 * x[2]]))
    expr = fem.Expression(ufl.grad(v), pts)
    nloc = mesh.topology.index_map(tdim).size_local
    cells = np.arange(nloc, dtype=np.int32)
    vals = expr.eval(mesh, cells)
    diag = vals.reshape(nloc, pts.shape[0], 3, 3)[0, 0].diagonal()
    # Function.interpolate(Expression) into the quadrature space
    L = fem.Function(Q)
    L.interpolate(expr)
    same = np.allclose(
        L.x.array.reshape(-1, pts.shape[0] * 9)[:nloc], vals.reshape(nloc, -1)
    )
    return (
        f"eval returns {type(vals).__name__} shape {vals.shape} (ncells, npts*9) dtype {vals.dtype}; "
        f"grad diag {diag}; Q.interpolate(expr) matches eval: {same}"
    )


@check("fem.assemble_vector(fem.form(ufl.inner(sig, ufl.grad(w))*ufl.dx)) -> la.Vector")
def _():
    qe = basix.ufl.quadrature_element(
        mesh.basix_cell(), value_shape=(3, 3), scheme="default", degree=2
    )
    Q = fem.functionspace(mesh, qe)
    sig = fem.Function(Q)
    sig.x.array[:] = np.tile(np.eye(3).ravel(), sig.x.array.size // 9)
    w = ufl.TestFunction(V)
    F = fem.form(ufl.inner(sig, ufl.grad(w)) * ufl.dx(metadata={"quadrature_degree": 2}))
    b = fem.assemble_vector(F)
    b.scatter_reverse(la.InsertMode.add)
    b.scatter_forward()
    s = comm.allreduce(b.array[: V.dofmap.index_map.size_local * 3].sum(), op=MPI.SUM)
    return (
        f"{type(b).__module__}.{type(b).__name__}, .array shape {b.array.shape}; "
        f"scatter_reverse(la.InsertMode.add) ok; sum of owned entries {s:.3e} (~0: div(I)=0)"
    )


@check("u.x.scatter_forward(), u.x.array, u.x.petsc_vec")
def _():
    u = fem.Function(V)
    u.x.array[:] = 1.0
    u.x.scatter_forward()
    u.x.scatter_reverse(la.InsertMode.add)
    pv = u.x.petsc_vec
    return f"u.x is {type(u.x).__name__}, array {u.x.array.shape}, petsc_vec {type(pv).__name__}"


@check("mesh.geometry.x, mesh.geometry.dofmap, V.dofmap.list")
def _():
    x = mesh.geometry.x
    gd = mesh.geometry.dofmap
    dl = V.dofmap.list
    return (
        f"geometry.x {type(x).__name__} {x.shape} {x.dtype} writeable={x.flags.writeable}; "
        f"geometry.dofmap {type(gd).__name__} {gd.shape} {gd.dtype}; "
        f"V.dofmap.list {type(dl).__name__} {dl.shape} {dl.dtype}"
    )


@check("mesh.topology.index_map(tdim).size_local / .num_ghosts")
def _():
    im = mesh.topology.index_map(tdim)
    mesh.topology.create_connectivity(0, tdim)
    iv = mesh.topology.index_map(0)
    return (
        f"cells size_local={im.size_local} num_ghosts={im.num_ghosts} size_global={im.size_global}; "
        f"vertices size_local={iv.size_local} num_ghosts={iv.num_ghosts}"
    )


@check("dolfinx.mesh.h / dolfinx.cpp.mesh.h (cell size)")
def _():
    nc = mesh.topology.index_map(tdim).size_local
    cells = np.arange(nc, dtype=np.int32)
    out = []
    h = None
    if hasattr(dmesh, "h"):
        h = dmesh.h(mesh, tdim, cells)
        out.append(f"dolfinx.mesh.h(mesh, tdim, cells) -> {h.shape} min {h.min():.4f} max {h.max():.4f}")
    else:
        out.append("dolfinx.mesh.h missing")
    try:
        h2 = dolfinx.cpp.mesh.h(mesh._cpp_object, tdim, cells)
        out.append(f"dolfinx.cpp.mesh.h(mesh._cpp_object, tdim, cells) -> {h2.shape}")
    except Exception as e:  # noqa: BLE001
        out.append(f"dolfinx.cpp.mesh.h(mesh._cpp_object, ...) fails: {type(e).__name__}: {e}")
    if h is None and "fails" in out[-1]:
        raise RuntimeError("; ".join(out))
    return "; ".join(out)


@check('io.XDMFFile(comm, path, "w").write_mesh / write_function(u, t)')
def _():
    d = tempfile.mkdtemp() if rank == 0 else None
    d = comm.bcast(d, root=0)
    path = os.path.join(d, "check.xdmf")
    u = fem.Function(V, name="u")
    u.interpolate(lambda x: x)
    with dolfinx.io.XDMFFile(comm, path, "w") as f:
        f.write_mesh(mesh)
        f.write_function(u, 0.0)
        u.x.array[:] *= 2
        f.write_function(u, 0.1)
    comm.barrier()
    files = sorted(os.listdir(d))
    vtx = hasattr(dolfinx.io, "VTXWriter")
    return f"wrote {files}; VTXWriter available: {vtx}"


@check('lumped mass: ufl.dx(scheme="vertex", metadata={"quadrature_rule": "vertex", ...})')
def _():
    rho = 2.0
    u = ufl.TrialFunction(V)
    w = ufl.TestFunction(V)
    one = fem.Function(V)
    one.x.array[:] = 1.0
    out = []
    for label, measure in [
        ('dx(metadata={"quadrature_rule": "vertex", "quadrature_degree": 1})',
         ufl.dx(metadata={"quadrature_rule": "vertex", "quadrature_degree": 1})),
        ('dx(scheme="vertex", degree=1)', ufl.dx(scheme="vertex", degree=1)),
    ]:
        # row sum of the mass matrix == action on the constant field
        form = fem.form(rho * ufl.inner(one, w) * measure)
        m = fem.assemble_vector(form)
        m.scatter_reverse(la.InsertMode.add)
        nown = V.dofmap.index_map.size_local * 3
        total = comm.allreduce(m.array[:nown].sum(), op=MPI.SUM) / 3
        nmin = comm.allreduce(m.array[:nown].min(), op=MPI.MIN)
        # check the vertex-rule matrix is diagonal (serial is enough)
        A = fem.assemble_matrix(fem.form(rho * ufl.inner(u, w) * measure))
        A.scatter_reverse()
        dense = A.to_dense() if comm.size == 1 else None
        diag = "" if dense is None else f", diagonal={np.allclose(dense, np.diag(np.diag(dense)))}"
        out.append(f"{label}: total mass {total:.6f} (exact {rho:.6f}), min nodal {nmin:.4f}{diag}")
    return "; ".join(out)


@check('vertex-rule lumped mass of a P1/Q1 vector space on every cell type')
def _():
    out = []
    for ct in ["triangle", "quadrilateral", "tetrahedron", "hexahedron"]:
        cell = getattr(dmesh.CellType, ct)
        if ct in ("triangle", "quadrilateral"):
            m = dmesh.create_rectangle(comm, [[0.0, 0.0], [2.0, 1.0]], [3, 2], cell_type=cell)
        else:
            m = dmesh.create_box(comm, [[0.0, 0.0, 0.0], [2.0, 1.0, 1.0]], [3, 2, 2], cell_type=cell)
        gd = m.geometry.dim
        W = fem.functionspace(m, ("Lagrange", 1, (gd,)))
        w = ufl.TestFunction(W)
        u = ufl.TrialFunction(W)
        one = fem.Constant(m, np.ones(gd))
        dxv = ufl.dx(metadata={"quadrature_rule": "vertex", "quadrature_degree": 1})
        b = fem.assemble_vector(fem.form(3.0 * ufl.inner(one, w) * dxv))
        b.scatter_reverse(la.InsertMode.add)
        nown = W.dofmap.index_map.size_local * gd
        total = comm.allreduce(b.array[:nown].sum(), op=MPI.SUM) / gd
        A = fem.assemble_matrix(fem.form(3.0 * ufl.inner(u, w) * dxv))
        A.scatter_reverse()
        diag = ""
        if comm.size == 1:
            D = A.to_dense()
            diag = f" diagonal={np.allclose(D, np.diag(np.diag(D)))}"
        out.append(f"{ct}: total {total:.6f} (exact {3.0 * 2.0:.1f}){diag}")
    return "; ".join(out)


@check('ufl.dx(metadata={"quadrature_degree": 2})')
def _():
    c = fem.assemble_scalar(fem.form(fem.Constant(mesh, 1.0) * ufl.dx(metadata={"quadrature_degree": 2})))
    return f"volume {comm.allreduce(c, op=MPI.SUM):.6f}"


@check("basix.make_quadrature / QuadratureType / default_scalar_type / fem.petsc / gmshio")
def _():
    pts, wts = basix.make_quadrature(mesh.basix_cell(), 2)
    out = [f"make_quadrature(cell, 2): {pts.shape} pts, sum w {wts.sum():.4f}"]
    out.append(f"QuadratureType members: {[n for n in dir(basix.QuadratureType) if not n.startswith('_')][:6]}")
    out.append(f"default_scalar_type {dolfinx.default_scalar_type}")
    importlib.import_module("dolfinx.fem.petsc")
    out.append("dolfinx.fem.petsc imports")
    from dolfinx.io import gmshio

    out.append(f"gmshio.model_to_mesh: {hasattr(gmshio, 'model_to_mesh')}")
    return "; ".join(out)


ok = all(r[0] for r in results)
if rank == 0:
    print(f"dolfinx {dolfinx.__version__}, basix {basix.__version__}, numpy {np.__version__}, "
          f"python {sys.version.split()[0]}, ranks {comm.size}")
    for good, name, out in results:
        print(f"{'OK  ' if good else 'FAIL'} {name}\n     -> {out}")
sys.exit(0 if comm.allreduce(ok, op=MPI.LAND) else 1)
