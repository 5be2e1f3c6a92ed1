#!/usr/bin/env bash
# The main job: set-up if needed, then the FE block-wave demo (the cylinder water impact
# replaces it once the SPH and coupling issues land). Outputs go to demos/out/.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$ROOT"
mpirun -n 2 --oversubscribe "$PY" demos/fe_wave_bar.py "$@"
echo "plots, results.json and XDMF files: $ROOT/demos/out/fe_wave_bar/"
