"""Constitutive models on arrays of point states (FE quadrature points or SPH particles).

This subpackage imports nothing else of fenics_sph: arrays in, arrays out.
"""

from fenics_sph.materials.base import Material, MaterialState
from fenics_sph.materials.elastic import LinearElastic
from fenics_sph.materials.eos import EOS, IdealGas, LinearPolynomial, MieGruneisen, Murnaghan
from fenics_sph.materials.fluid import Fluid

__all__ = [
    "EOS",
    "Fluid",
    "IdealGas",
    "LinearElastic",
    "LinearPolynomial",
    "Material",
    "MaterialState",
    "MieGruneisen",
    "Murnaghan",
]
