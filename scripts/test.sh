#!/usr/bin/env bash
# The test command: set-up if needed, the serial suite, the MPI tests on 2 ranks, then the
# particle MPI tests (marker `mpi3`) on 3 ranks. Fails if any fails. Tests marked `slow`
# are left out (run them with -m slow).
set -uo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh" || exit 1
cd "$ROOT"
export CI="${CI:-1}"

echo "== serial suite"
timeout 1500 "$PY" -m pytest -q -p no:cacheprovider --timeout=600 tests "$@"
serial=$?

echo "== MPI tests, mpirun -n 2"
timeout 1200 mpirun -n 2 --oversubscribe "$PY" -m pytest -q -p no:cacheprovider --timeout=600 -m "mpi and not slow" --color=no tests "$@"
parallel=$?
[ $parallel -eq 5 ] && { echo "no MPI tests collected"; parallel=0; }

echo "== MPI tests on 3 ranks (marker mpi3), mpirun -n 3"
timeout 900 mpirun -n 3 --oversubscribe "$PY" -m pytest -q -p no:cacheprovider --timeout=600 -m "mpi3 and not slow" --color=no tests "$@"
parallel3=$?
[ $parallel3 -eq 5 ] && { echo "no mpi3 tests collected"; parallel3=0; }

echo "serial: exit $serial, mpirun -n 2: exit $parallel, mpirun -n 3: exit $parallel3"
[ $serial -eq 0 ] && [ $parallel -eq 0 ] && [ $parallel3 -eq 0 ]
