#!/usr/bin/env bash
# The main job: set-up if needed, then the quick 10.6 m/s case of the rigid half cylinder
# dropped on water (thesis ch. 6) on 2 ranks. Outputs go to demos/out/.
# Full resolution: .venv/bin/python demos/cylinder_water_impact.py (about 12 min serially).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$ROOT"
mpirun -n 2 --oversubscribe "$PY" demos/cylinder_water_impact.py --quick "$@"
echo "plots, results.json and XDMF files: $ROOT/demos/out/cylinder_water_impact/"
