#!/usr/bin/env bash
# The main job: set-up if needed, then the quick 10.6 m/s case of the elastic FE half
# cylinder dropped on SPH water (thesis ch. 6) on 2 ranks. Outputs go to demos/out/.
# Full resolution: .venv/bin/python demos/cylinder_water_impact.py (6500 steps, 14-27 min
# serially on the shared machine; docs/validation.md).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$ROOT"
mpirun -n 2 --oversubscribe "$PY" demos/cylinder_water_impact.py --quick "$@"
echo "plots, results.json and XDMF files: $ROOT/demos/out/cylinder_water_impact/"
