"""Output: XDMF files of the bodies (more writers, probes and checkpoints: issue 6)."""

from fenics_sph.io.xdmf import XDMF

__all__ = ["XDMF"]
