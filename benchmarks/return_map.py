"""Quadrature-point updates per second of the Hill48 return map with mixed hardening.

Usage::

    .venv/bin/python benchmarks/return_map.py [--n 200000] [--repeat 20] [--threads 1 2]

Measures ``material.update`` (the whole call: rotation with the spin, material axes,
elastic predictor, return map, energy, wave speed) on ``n`` points for

* elastic steps: small strain increments of alternating sign, no point yields;
* plastic steps: every point on the surface and loaded further, a return map at every
  point (Hill48 of thesis Table 7.6, beta = 0.5; with its orthotropic elasticity and with
  isotropic elasticity, which skips two rotations per elastic step);

also the closed-form von Mises radial return for comparison. Prints a table (best and
median wall-clock rate, and updates per CPU-second of the process, i.e. per core, which a
shared machine disturbs less) and a JSON line. Figures recorded in docs/materials.md.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numba
import numpy as np

import fenics_sph.materials as fm


def _loads(n, rng, scale):
    D = rng.normal(size=(n, 3, 3)) * scale
    D = 0.5 * (D + D.transpose(0, 2, 1))
    W = rng.normal(size=(n, 3, 3)) * scale * 0.1
    W = 0.5 * (W - W.transpose(0, 2, 1))
    return np.ascontiguousarray(D), np.ascontiguousarray(W)


def bench(material, n, repeat, plastic, dt=1e-6):
    rng = np.random.default_rng(0)
    s = material.create_state(n)
    if plastic:
        D, W = _loads(n, rng, 2e4)          # 2e-2 strain per step: far beyond yield
        for _ in range(3):
            material.update(s, D, W, dt)    # onto the surface
        before = s.eps_p.copy()
        material.update(s, D, W, dt)
        assert np.all(s.eps_p > before), "not every point is plastic"
    else:
        D, W = _loads(n, rng, 1.0)          # 1e-6 strain per step
        Dm = -D
    material.update(s, D, W, dt)            # compile / warm
    times = []
    cpu = []
    for k in range(repeat):
        c0 = time.process_time()
        t0 = time.perf_counter()
        material.update(s, D if (plastic or k % 2 == 0) else Dm, W, dt)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    if plastic:
        assert np.all(s.history[:, 7] > 0)
    else:
        assert np.all(s.eps_p == 0)
    best = min(times)
    # CPU time of the process (all its threads): updates per CPU-second is the per-core
    # throughput, and it is not inflated by waiting for a core on a shared machine
    return n / best, n / float(np.median(times)), n / float(np.median(cpu))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args(argv)
    hill = fm.Hill48(
        (72e9, 66e9, 72e9), (0.36, 0.3025, 0.33), 2710.0, 360e6, 667e6, 0.5, R=3.444,
        P=0.612, Q_xy=0.821, shear_moduli=28e9)
    hill_iso_e = fm.Hill48(72e9, 0.33, 2710.0, 360e6, 667e6, 0.5, R=3.444, P=0.612,
                           Q_xy=0.821)
    vm = fm.VonMises(210e9, 0.3, 7850.0, 600e6, 1e9, 0.5)
    rows = []
    for nt in args.threads:
        if nt > numba.config.NUMBA_NUM_THREADS:
            continue
        numba.set_num_threads(nt)
        for name, mat in (("Hill48 mixed", hill), ("Hill48 mixed, isotropic E", hill_iso_e),
                          ("von Mises closed form", vm)):
            for plastic in (False, True):
                best, med, per_cpu = bench(mat, args.n, args.repeat, plastic)
                rows.append({"model": name, "step": "plastic" if plastic else "elastic",
                             "threads": nt, "best_per_s": best, "median_per_s": med,
                             "per_cpu_s": per_cpu})
    print(f"{'model':26s} {'step':8s} {'threads':>7s} {'best M/s':>9s} {'median M/s':>11s} "
          f"{'M/CPU-s':>8s}")
    for r in rows:
        print(f"{r['model']:26s} {r['step']:8s} {r['threads']:7d} "
              f"{r['best_per_s'] / 1e6:9.2f} {r['median_per_s'] / 1e6:11.2f} "
              f"{r['per_cpu_s'] / 1e6:8.2f}")
    print(json.dumps({"n": args.n, "repeat": args.repeat, "machine": platform.platform(),
                      "processor": platform.processor(), "numba": numba.__version__,
                      "rows": rows}))


if __name__ == "__main__":
    main()
