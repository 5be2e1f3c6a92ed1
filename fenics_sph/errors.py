"""Errors shared by every part of the package (importable from anywhere: no imports)."""

__all__ = ["SimulationError"]


class SimulationError(RuntimeError):
    """A run that went wrong: non-finite state, an inverted element, an escaping particle.

    The message names the body, the step, the time and where (cell, node or particle).
    """
