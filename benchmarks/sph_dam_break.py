"""Throughput of the SPH particle body on PySPH's ``dam_break_2d`` geometry.

A water column 1 m wide and 2 m high in a 4 m x 4 m container (PySPH
``examples/dam_break_2d.py``), particle spacing dx, h = 1.3 dx, Tait EOS
(gamma = 7, c0 = 10 sqrt(2 g H)), Monaghan viscosity alpha = 0.1, beta = 0, continuity
density. The walls are 4 layers of particles of the same body held at rest (dynamic
boundary particles: their density follows the continuity equation, their pressure pushes
the water back). At dx = 0.01 that is 20,000 water and about 4,900 wall particles.

For every size (N, 2N, 4N: dx, dx/sqrt2, dx/2) and every thread count, the script runs a
fixed number of steps after a short warm-up and prints the particle updates per second
(particles x steps / wall time) and the time shares of the neighbour search, the density
and material update (``update_state``), the forces (``compute_forces``) and the
integration (``advance``); the rest is the driver.

Run::

    .venv/bin/python benchmarks/sph_dam_break.py                   # dx = 0.01, 1 and 2 threads
    .venv/bin/python benchmarks/sph_dam_break.py --dx 0.02 --steps 20 --threads 1

This is a measurement, not a test.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import fenics_sph.materials as fm
from fenics_sph import _numba
from fenics_sph.particles import ParticleBody
from fenics_sph.simulation import Simulation

G = 9.81
RHO0 = 1000.0


def dam_break(dx: float, layers: int = 4, skin: float = 0.1) -> ParticleBody:
    """The dam-break particle body (water + wall particles held at rest)."""
    fw, fh, cw, ch = 1.0, 2.0, 4.0, 4.0
    c0 = 10.0 * np.sqrt(2.0 * G * fh)
    eos = fm.Murnaghan(RHO0, RHO0 * c0 ** 2 / 7.0, 7.0)
    nx, ny = round(fw / dx), round(fh / dx)
    gx, gy = np.meshgrid((np.arange(nx) + 0.5) * dx, (np.arange(ny) + 0.5) * dx, indexing="ij")
    water = np.stack([gx.ravel(), gy.ravel()], axis=1)
    # walls: `layers` rows below y = 0 and beside x = 0 and x = cw, up to the container height
    wx = np.arange(-layers, round(cw / dx) + layers) * dx + 0.5 * dx
    wy = np.arange(-layers, round(ch / dx)) * dx + 0.5 * dx
    WX, WY = np.meshgrid(wx, wy, indexing="ij")
    wall = np.stack([WX.ravel(), WY.ravel()], axis=1)
    keep = (wall[:, 1] < 0.0) | (wall[:, 0] < 0.0) | (wall[:, 0] > cw)
    wall = wall[keep]
    x = np.concatenate([water, wall])
    body = ParticleBody(x, volumes=dx * dx, h=1.3 * dx, spacing=dx,
                        material=fm.Fluid(RHO0, eos), gravity=[0.0, -G], alpha=0.1,
                        beta=0.0, name="dam", skin=skin)
    body.n_water = water.shape[0]
    body.prescribe_velocity(lambda p: (p[1] < 0.0) | (p[0] < 0.0) | (p[0] > cw), (0.0, 0.0))
    return body


def measure(dx: float, steps: int, threads: int, warmup: int = 5, skin: float = 0.1,
            repeat: int = 1) -> dict:
    """Time ``steps`` steps after ``warmup``; with ``repeat`` > 1 the fastest of that many
    consecutive blocks of ``steps`` steps is kept (the machine may be shared)."""
    _numba.set_num_threads(threads)
    body = dam_break(dx, skin=skin)
    sim = Simulation([body])
    for _ in range(warmup):
        sim.step()
    best = None
    for _ in range(max(1, repeat)):
        timings = dict.fromkeys(body.timings, 0.0)
        body.timings = timings
        builds0 = body.n_builds
        t0 = time.perf_counter()
        c0 = time.process_time()
        for _ in range(steps):
            sim.step()
        wall_k = time.perf_counter() - t0
        cpu_k = time.process_time() - c0
        if best is None or wall_k < best[0]:
            best = (wall_k, timings, body.n_builds - builds0, cpu_k)
    wall, body.timings, builds, cpu = best
    n = body.n_owned
    shares = {k: v / wall for k, v in body.timings.items()}
    shares["driver"] = 1.0 - sum(shares.values())
    return {"dx": dx, "n": n, "water": body.n_water, "threads": threads, "steps": steps,
            "time": wall, "updates_per_s": n * steps / wall, "shares": shares,
            "cpu": cpu, "updates_per_cpu_s": n * steps / cpu,
            "builds": builds,
            "pairs_per_particle": float(np.diff(body.nlist.offsets).mean())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dx", type=float, default=0.01, help="particle spacing of size N, m")
    ap.add_argument("--steps", type=int, default=40, help="timed steps per run")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=3,
                    help="keep the fastest of this many consecutive blocks of --steps steps")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 2, 4],
                    help="multiples of N (particle count scales with 1/dx^2)")
    ap.add_argument("--skin", type=float, default=0.1,
                    help="Verlet skin (fraction of 2h); 0 rebuilds the list every half step "
                         "(twice a step), as codes without a Verlet list do")
    args = ap.parse_args()
    print(f"# machine: {platform.processor() or platform.machine()}, {platform.platform()}, "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start")
    print(f"# skin = {args.skin}, steps = {args.steps} (fastest of {args.repeat}), "
          f"dx(N) = {args.dx}")
    print("# numba threads available:", _numba.num_threads(), "(max",
          __import__("numba").config.NUMBA_NUM_THREADS, ")")
    measure(args.dx * 4, 3, 1, warmup=1)        # compile (cached afterwards)
    print("# Mupd/s: particles x steps / wall time; Mupd/cpu-s: the same per CPU second of "
          "this process (with 1 thread: the throughput of one core while the machine is "
          "shared); x1thr: wall-time speed-up over the first thread count, same process")
    print(f"{'N':>8} {'water':>7} {'thr':>3} {'steps':>5} {'time/s':>7} {'Mupd/s':>7} "
          f"{'Mupd/cpu-s':>10} {'x1thr':>5} "
          f"{'nbr':>5} {'dens':>5} {'force':>5} {'integ':>5} {'drv':>5} {'builds':>6}")
    for mult in args.sizes:
        dx = args.dx / np.sqrt(mult)
        ref = None
        for thr in args.threads:
            r = measure(dx, args.steps, thr, skin=args.skin, repeat=args.repeat)
            ref = ref or r["time"]
            s = r["shares"]
            print(f"{r['n']:8d} {r['water']:7d} {thr:3d} {r['steps']:5d} {r['time']:7.2f} "
                  f"{r['updates_per_s'] / 1e6:7.3f} {r['updates_per_cpu_s'] / 1e6:10.3f} "
                  f"{ref / r['time']:5.2f} {s['neighbours']:5.2f} {s['density']:5.2f} "
                  f"{s['forces']:5.2f} {s['integration']:5.2f} {s['driver']:5.2f} "
                  f"{r['builds']:6d}  load {os.getloadavg()[0]:.1f}", flush=True)


if __name__ == "__main__":
    main()
