"""fenics_sph: explicit dynamics and SPH for FEniCSx.

The public API a user scripts with: :class:`Simulation` and the subpackages
``explicit``, ``particles``, ``coupling``, ``materials`` and ``io``.
"""

from fenics_sph import _numba  # noqa: F401  (sets the thread count once)
from fenics_sph import coupling, explicit, io, materials, particles
from fenics_sph.simulation import Simulation, SimulationError

__version__ = "0.1.0"

__all__ = ["Simulation", "SimulationError", "coupling", "explicit", "io", "materials", "particles",
           "__version__"]
