"""XDMF output of FE bodies through dolfinx (ParaView opens it).

Each FE body is written to ``{path}_{body}.xdmf`` (+ ``.h5``): the mesh in its reference
configuration once, then at every output time the P1 fields ``displacement``,
``velocity``, ``acceleration`` and the cell (DG0) fields ``stress`` (3x3 tensor, Pa),
``pressure`` (Pa) and ``plastic_strain``. In ParaView apply "Warp By Vector" with the
displacement to see the current configuration.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

import dolfinx.fem as fem
import dolfinx.io

from fenics_sph import _compat

__all__ = ["XDMF"]


class XDMF:
    """Writes every FE body of a simulation to XDMF at a set interval.

    Args:
        path: the output path prefix (a folder is created if needed); ``.xdmf`` files are
            named ``{path}_{body}.xdmf``.
        every: output interval, s (> 0); ``None`` writes after every step.
    """

    def __init__(self, path: str | os.PathLike, every: float | None = None):
        if every is not None and not float(every) > 0.0:
            raise ValueError(f"every={every!r}: the output interval must be > 0 s")
        self.path = Path(path)
        self.every = None if every is None else float(every)
        self._files: dict[str, tuple] = {}
        self._next = 0.0
        self._last_t = None
        self.count = 0

    def open(self, sim) -> None:
        """Create the folder and open one file per FE body (collective); raises a ValueError
        before the run if the path cannot be written."""
        parent = self.path.parent
        comm = sim.comm
        err = None
        if comm.rank == 0:
            try:
                parent.mkdir(parents=True, exist_ok=True)
                probe = parent / f".{self.path.name}.write-test"
                probe.write_text("")
                probe.unlink()
            except OSError as e:
                err = str(e)
        err = comm.bcast(err, root=0)
        if err is not None:
            raise ValueError(f"path={str(self.path)!r}: cannot write there ({err})")
        for body in sim.bodies:
            if not hasattr(body, "V") or not hasattr(body, "stress_cells"):
                continue  # particle bodies have their own writer
            f = dolfinx.io.XDMFFile(body.comm, str(self.path) + f"_{body.name}.xdmf", "w")
            mesh = body.mesh
            # the reference configuration
            x_now = mesh.geometry.x.copy()
            mesh.geometry.x[:] = body._X0
            f.write_mesh(mesh)
            mesh.geometry.x[:] = x_now
            S = _compat.tensor_space(mesh, "DG", 0, (3, 3))
            P = _compat.scalar_space(mesh, "DG", 0)
            stress = fem.Function(S, name="stress")
            pressure = fem.Function(P, name="pressure")
            eps_p = fem.Function(P, name="plastic_strain")
            cells = _compat.dofmap_list(P)[: body.num_cells, 0]
            self._files[body.name] = (body, f, stress, pressure, eps_p, cells)

    def maybe_write(self, sim) -> None:
        if self.every is None or sim.t >= self._next * (1.0 - 1e-12):
            self.write(sim)
            if self.every is not None:
                while self._next <= sim.t * (1.0 + 1e-12):
                    self._next += self.every

    def write(self, sim) -> None:
        """Write every FE body at the current time (collective)."""
        t = float(sim.t)
        for body, f, stress, pressure, eps_p, cells in self._files.values():
            s = body.stress_cells()
            full = stress.x.array.reshape(-1, 9)
            full[cells] = s[:, [0, 3, 5, 3, 1, 4, 5, 4, 2]]
            pressure.x.array[cells] = -s[:, :3].sum(axis=1) / 3.0
            ep = body.state.eps_p.reshape(body.num_cells, body.nqp).mean(axis=1)
            eps_p.x.array[cells] = ep
            for fn in (stress, pressure, eps_p):
                fn.x.scatter_forward()
            for fn in (body.u, body.v, body.a, stress, pressure, eps_p):
                f.write_function(fn, t)
        self._last_t = t
        self.count += 1

    def write_final(self, sim) -> None:
        """On a failed run the outputs already written stay as they are (nothing is
        written of a state that is no longer good)."""

    def close(self) -> None:
        for _, f, *_ in self._files.values():
            f.close()
        self._files.clear()
