"""The SPH demos run (quick mode, ``CI=1``) and pass their own assertions."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

DEMOS = sorted((Path(__file__).parent.parent / "demos").glob("sph_*.py"))


@pytest.mark.parametrize("demo", DEMOS, ids=[d.stem for d in DEMOS])
def test_sph_demo(demo):
    env = dict(os.environ, CI="1")
    res = subprocess.run([sys.executable, str(demo)], env=env, capture_output=True, text=True,
                         check=False,
                         timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
