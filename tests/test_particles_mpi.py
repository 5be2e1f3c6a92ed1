"""The particle body under MPI: particles are replicated on every rank (for now), so every
rank must take the same (collective) time step and hold the same state."""

import numpy as np
import pytest
from mpi4py import MPI

import fenics_sph.materials as fm
from fenics_sph.particles import ParticleBody
from fenics_sph.simulation import Simulation


@pytest.mark.mpi
def test_replicated_particles_agree_across_ranks():
    comm = MPI.COMM_WORLD
    eos = fm.Murnaghan(1000.0, 1000.0 * 20.0 ** 2 / 7.0, 7.0)
    body = ParticleBody.box([0, 0], [0.1, 0.1], 0.01, material=fm.Fluid(1000.0, eos),
                            gravity=[0.0, -9.81], comm=comm, courant=0.3 - 0.1 * (comm.rank % 2))
    body.symmetry_plane([0.0, 0.0], [0.0, 1.0])
    # a rank-dependent Courant number gives different local time steps: the collective
    # MIN must still give one step on every rank, and the same state
    sim = Simulation([body])
    sim.run(1.0, max_steps=10)
    dts = comm.allgather(sim.dt)
    assert all(d == dts[0] for d in dts)
    xs = comm.allgather(body.x.copy())
    for x in xs[1:]:
        assert np.array_equal(x, xs[0])
