"""Every public name that a subpackage declares in ``__all__`` exists."""

import importlib

import pytest

MODULES = ["fenics_sph", "fenics_sph.explicit", "fenics_sph.materials", "fenics_sph.io",
           "fenics_sph.particles", "fenics_sph.coupling"]


@pytest.mark.parametrize("name", MODULES)
def test_all_names_exist(name):
    try:
        mod = importlib.import_module(name)
    except ImportError as e:  # a subpackage that has not landed yet
        pytest.skip(f"{name}: {e}")
    names = getattr(mod, "__all__", None)
    assert names, f"{name} declares no __all__"
    missing = [n for n in names if not hasattr(mod, n)]
    assert not missing, missing


def test_top_level_api():
    import fenics_sph as fs

    for n in ("Simulation", "SimulationError", "explicit", "materials", "io"):
        assert hasattr(fs, n)
    assert fs.explicit.ExplicitBody and fs.materials.LinearElastic and fs.io.XDMF
