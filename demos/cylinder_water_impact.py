# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A rigid half cylinder dropped on water (thesis ch. 6)
#
# The CAST drop tests (Politecnico di Milano): a half cylinder of radius $R = 121$ mm and
# length 1 m, 20 kg, falls curved side first onto still water at $V_0$ = 3.3, 7.8 or
# 10.6 m/s. Measured peak accelerations (CFC 1000): 20.2-22.8 g, 41.1-41.5 g and
# 81.0-82.9 g; at 10.6 m/s the pulse lasts about 9.7 ms. The thesis got 83.5-84.0 g and a
# 7 ms pulse at 10.6 m/s.
#
# Model (axes: $x$ across the cylinder, $y$ up, $z$ along its axis): the quarter model
# $x \ge 0$, $z \ge 0$ with symmetry planes $x = 0$ and $z = 0$, so the cylinder part is
# $L/2 = 0.5$ m long, carries $M = 20/4 = 5$ kg and only translates in $y$.
#
# * **Water**: SPH particles on a lattice of spacing $dp$ = 1.5 cm ($h$ = 1.7 cm) filling
#   $0 < x < 25$ cm, $-30 < y < 0$ cm, $0 < z < 60$ cm (the thesis's 60 x 25 x 30 cm block;
#   12 000 particles), a `Fluid` with the Mie-Gruneisen EOS of thesis Table 6.2
#   ($\rho_0 = 1000$ kg/m$^3$, $C_0 = 1482.9$ m/s, $S_1 = 2.0367$, $\Gamma_0 = 1$,
#   $a = 0.5$), Monaghan's viscosity $\alpha = 0.02$, $\beta = 0$ (with $\alpha = 1$ and
#   the physical sound speed the water acted like syrup and stopped the cylinder within
#   3 ms). The symmetry planes and
#   free-slip walls at the bottom and the two outer sides are ghost-particle planes. No
#   gravity in the water: over 40 ms hydrostatics does not matter next to the impact
#   pressures, and the block then starts in equilibrium.
# * **Cylinder**: rigid (`fenics_sph.coupling.RigidBody`), seen by the water through points
#   of spacing $dp$ placed $dp/2$ inside its curved surface and its end face (so that the
#   contact, acting at $r < dp$, starts when the water surface reaches the cylinder). The
#   points are continued by a band of $2h$ across each symmetry plane: a water particle near
#   a plane then feels the mirrored half of the cylinder too, and the forces on the band
#   points stand in for those of the water's mirror images on the real points, so the
#   resultant is the quarter model's. Gravity $g = 9.81$ m/s$^2$ acts on the cylinder.
# * **Contact**: the potential of theory.md section 5 (smooth form, $n = 4$) with
#   $K = k_K \rho_0 C_0^2$, $k_K = 0.01$, and persistency on (no force while a pair
#   separates: the water does not stick to the cylinder; this dissipates energy, reported).
#
# The accelerometer reading is $a = F_y / M$ with $F_y$ the contact force on the cylinder,
# sampled every step and CFC 1000 filtered (SAE J211, `fenics_sph.io.cfc_filter`) as in
# the tests; peak $a/g$ and the pulse length (time between the first and last crossing of
# 10% of the peak, and the width at half the peak) go to `results.json`.
#
# Run: `python demos/cylinder_water_impact.py` (full resolution, 10.6 m/s, 40 ms);
# `--quick` (spacing 3.5 cm, 6 ms: a smoke run, far from converged); `--speed 3.3` etc. Output in
# `demos/out/cylinder_water_impact/`.

# +
import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

import fenics_sph as fs
from fenics_sph.io.cfc import cfc_filter

parser = argparse.ArgumentParser(description="rigid half cylinder on water (ch. 6)")
parser.add_argument("--quick", action="store_true", help="coarse and short (the tests)")
parser.add_argument("--speed", type=float, default=10.6, help="impact speed, m/s")
parser.add_argument("--spacing", type=float, default=None, help="particle spacing, m")
parser.add_argument("--t-end", type=float, default=None, help="end time, s")
parser.add_argument("--K", type=float, default=0.01, help="K / (rho0 C0^2)")
parser.add_argument("--alpha", type=float, default=0.02, help="SPH artificial viscosity")
parser.add_argument("--cylinder", choices=("points", "fe"), default="points",
                    help="contact points on the surface, or a gmsh FE mesh made rigid")
parser.add_argument("--out", default=None)
args, _ = parser.parse_known_args()
comm = MPI.COMM_WORLD
_log = logging.getLogger("fenics_sph")
_log.setLevel(logging.INFO)
_log.addHandler(logging.StreamHandler())
_log.propagate = False
out = Path(args.out or Path(__file__).parent / "out" / "cylinder_water_impact")
quick = args.quick
measured = {10.6: (81.0, 82.9), 7.8: (41.1, 41.5), 3.3: (20.2, 22.8)}
thesis = {10.6: (83.5, 84.0), 7.8: (61.5, 62.3), 3.3: (19.1, 20.5)}

R, L_half, M = 0.121, 0.5, 20.0 / 4.0
dp = args.spacing or (0.035 if quick else 0.015)
h = dp * 1.7 / 1.5
t_end = args.t_end or (0.006 if quick else 0.040)
V0, g = args.speed, 9.81
W, D, Lw = 0.25, 0.30, 0.60
water_mat = fs.materials.Fluid(1000.0, fs.materials.MieGruneisen.water())
rho0, C0 = 1000.0, water_mat.eos.C
# -

# The water block and its planes.

# +
# the block's sides are whole multiples of dp, so that the walls lie dp/2 beyond the outer
# particles (their ghost images then sit dp from them)
W, D, Lw = (max(round(s / dp), 1) * dp for s in (W, D, Lw))
water = fs.particles.ParticleBody.box([0.0, -D, 0.0], [W, 0.0, Lw], dp, material=water_mat,
                                      h_factor=h / dp, name="water", alpha=args.alpha, beta=0.0)
for point, normal in (([0, 0, 0], [1, 0, 0]), ([0, 0, 0], [0, 0, 1]),
                      ([W, 0, 0], [1, 0, 0]), ([0, 0, Lw], [0, 0, 1]),
                      ([0, -D, 0], [0, 1, 0])):
    water.symmetry_plane(point, normal)
# -

# The cylinder's contact points: the curved surface at radius $R - dp/2$, angles
# $\varphi$ from the bottom in $[0, \pi/2]$ (continued below 0 by the band), along
# $0 < z < L/2$ (continued below 0), and the end face $z = L/2 - dp/2$. The lowest point
# starts $0.1\,dp$ beyond the contact distance above the water.

# +
r_p = R - 0.5 * dp
n_phi = max(round(0.5 * np.pi * r_p / dp), 1)
dphi = 0.5 * np.pi / n_phi
n_band = int(np.ceil(2.0 * h / dp))
phis = (np.arange(-n_band, n_phi) + 0.5) * dphi
zs = (np.arange(-n_band, round(L_half / dp)) + 0.5) * dp
y_top = float(water.x[:, 1].max())      # the top particles, dp/2 below the surface y = 0
y_c = y_top + 0.5 * dp + R + 0.1 * dp     # cylinder axis height at t = 0
P, Z = np.meshgrid(phis, zs, indexing="ij")
curved = np.stack([r_p * np.sin(P).ravel(), y_c - r_p * np.cos(P).ravel(), Z.ravel()], 1)
gx = (np.arange(-n_band, int(np.ceil(R / dp))) + 0.5) * dp
gy = y_c - (np.arange(int(np.ceil(R / dp))) + 0.5) * dp
GX, GY = np.meshgrid(gx, gy, indexing="ij")
inside = np.hypot(GX, GY - y_c) < r_p - 0.5 * dp
end = np.stack([GX[inside], GY[inside], np.full(inside.sum(), L_half - 0.5 * dp)], 1)
points = np.concatenate([curved, end])
cylinder = fs.coupling.RigidBody(points, M, spacing=dp, velocity=[0.0, -V0, 0.0],
                                 gravity=[0.0, -g, 0.0], free=[False, True, False],
                                 name="cylinder")
# -

# Alternatively (`--cylinder fe`) the quarter of the half cylinder is meshed with gmsh
# (tetrahedra of size dp) and made rigid: `RigidBody.from_fe` takes the FE body's boundary
# vertices as contact points, with the volumes of their lumped masses and the lengths of
# their edges, as the FE-SPH coupling does. The vertices lie on the surface (contact starts
# about dp/2 early, as the thesis remarks for FE nodes); those on the symmetry planes stand
# in for the band.

# +
if args.cylinder == "fe":
    import gmsh
    from dolfinx.io import gmshio

    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    if comm.rank == 0:
        occ = gmsh.model.occ
        cyl = occ.addCylinder(0, 0, 0, 0, 0, L_half, R)
        box = occ.addBox(0, -R, 0, R, R, L_half)       # the quarter x >= 0 below the axis
        vols, _ = occ.intersect([(3, cyl)], [(3, box)])
        occ.synchronize()
        gmsh.model.addPhysicalGroup(3, [v[1] for v in vols], 1)
        gmsh.option.setNumber("Mesh.CharacteristicLengthMax", dp)
        gmsh.model.mesh.generate(3)
    mesh, _, _ = gmshio.model_to_mesh(gmsh.model, comm, 0, gdim=3)
    gmsh.finalize()
    vol_q = 0.25 * np.pi * R ** 2 * L_half
    fe = fs.explicit.ExplicitBody(mesh, fs.materials.LinearElastic(0.6e9, 0.3, M / vol_q),
                                  name="cylinder")
    cylinder = fs.coupling.RigidBody.from_fe(fe, M, velocity=[0.0, -V0, 0.0],
                                             gravity=[0.0, -g, 0.0],
                                             free=[False, True, False])
    cylinder.x += [0.0, y_top + R + 1.1 * dp, 0.0]
contact = fs.coupling.ContactPotential(K=args.K * rho0 * C0 ** 2, n=4, persistency=True)
sim = fs.Simulation([water, cylinder], contact=contact)
if comm.rank == 0:
    print(f"{water.n_owned} water particles (dp = {dp * 100:.1f} cm, h = {h * 100:.2f} cm), "
          f"{cylinder.n_owned} cylinder points, V0 = {V0} m/s, to {t_end * 1e3:.0f} ms")
# -

# Run, recording the cylinder's acceleration, velocity and penetration every step, and
# writing the particles and the cylinder's points to XDMF every millisecond.

# +
hist = {"t": [], "a": [], "v": [], "y": [], "pairs": []}


def record(s):
    hist["t"].append(s.t)
    hist["a"].append(cylinder.acceleration[1])
    hist["v"].append(cylinder.velocity[1])
    hist["y"].append(cylinder.displacement[1])
    hist["pairs"].append(contact.active_pairs)


sim.add_hook(record)
if comm.rank == 0:
    out.mkdir(parents=True, exist_ok=True)
comm.barrier()
# water particles and cylinder points every millisecond: open cylinder.xdmf in ParaView
sim.output(fs.io.XDMF(out / "cylinder", every=1e-3,
                      fields=("velocity", "pressure", "density")))
wall = time.perf_counter()
sim.run(t_end, progress=30.0)
wall = time.perf_counter() - wall
sim.close()
e = sim.energies()
t = np.array(hist["t"])
a = np.array(hist["a"])
# -

# CFC 1000 filter, peak and pulse length; the time origin is the first contact.

# +
t_f, a_f = cfc_filter(t, a, 1000)
i0 = int(np.flatnonzero(np.array(hist["pairs"]) > 0)[0])
t0 = t[i0]
ipk = int(np.argmax(a_f))
peak = float(a_f[ipk])


def span(level):
    above = np.flatnonzero(a_f >= level * peak)
    return float(t_f[above[-1]] - t_f[above[0]])


a_raw_peak = float(a.max())
results = {
    "speed_m_s": V0, "spacing_m": dp, "h_m": h, "t_end_s": t_end, "quick": quick,
    "water_particles": water.n_owned, "cylinder_points": cylinder.n_owned,
    "cylinder": args.cylinder, "K_over_rho0_C0^2": args.K, "persistency": True, "alpha": args.alpha,
    "peak_g_cfc1000": peak / g, "peak_time_after_contact_s": float(t_f[ipk] - t0),
    "peak_g_unfiltered": a_raw_peak / g,
    "pulse_length_10pct_s": span(0.1), "pulse_width_half_peak_s": span(0.5),
    "measured_peak_g": measured.get(V0), "thesis_peak_g": thesis.get(V0),
    "velocity_end_m_s": float(hist["v"][-1]), "penetration_end_m": -float(hist["y"][-1]),
    "contact_dissipated_J": e["contact_dissipated"], "energy_total_J": e["total"],
    "steps": sim.step_count, "wall_s": wall, "ranks": comm.size,
}
if comm.rank == 0:
    print(json.dumps(results, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(12, 4))
    ax[0].plot((t - t0) * 1e3, a / g, c="0.8", lw=0.5, label="unfiltered")
    ax[0].plot((t_f - t0) * 1e3, a_f / g, label="CFC 1000")
    if V0 in measured:
        ax[0].axhspan(*measured[V0], color="g", alpha=0.3, label="measured peak")
        ax[0].axhspan(*thesis[V0], color="r", alpha=0.2, label="thesis")
    ax[0].set(xlabel="t after contact [ms]", ylabel="a / g",
              title=f"{V0} m/s, dp = {dp * 100:.1f} cm")
    ax[0].legend()
    ax[1].plot((t - t0) * 1e3, hist["v"])
    ax[1].set(xlabel="t after contact [ms]", ylabel="cylinder velocity [m/s]")
    fig.tight_layout()
    fig.savefig(out / "acceleration.png", dpi=110)
    fig = plt.figure(figsize=(6, 5))
    sel = np.abs(water.x[:, 2] - 0.25) < 0.5 * dp + 1e-9
    pr = water.pressure if not callable(water.pressure) else water.pressure()
    sc = plt.scatter(water.x[sel, 0], water.x[sel, 1], c=np.asarray(pr)[sel] / 1e3, s=8,
                     cmap="coolwarm")
    cs = np.abs(cylinder.x[:, 2] - 0.25) < 0.5 * dp + 1e-9
    plt.plot(cylinder.x[cs, 0], cylinder.x[cs, 1], "k.", ms=3)
    plt.colorbar(sc, label="p [kPa]")
    plt.gca().set_aspect("equal")
    plt.title(f"section z = 25 cm at t = {sim.t * 1e3:.1f} ms")
    fig.savefig(out / "section.png", dpi=110)
    plt.close("all")
    (out / "results.json").write_text(json.dumps(results, indent=2))
    np.savetxt(out / "acceleration.csv", np.stack([t_f - t0, a_f / g], 1), delimiter=",",
               header="t after contact [s], a/g CFC1000")
    print(f"plots, acceleration.csv and results.json in {out}")
    print(f"particles (XDMF, every ms): {out / 'cylinder.xdmf'}")
# -

# Checks: the cylinder is decelerated by the water (a positive peak, the velocity down
# drops), the run stays finite. The comparison with the measured peaks is reported, not
# asserted, because it does not hold yet: at 10.6 m/s the quick mode gives 1006 g and the
# full resolution (15 ms) 412 g with a 6.9 ms pulse, against the measured 81.0-82.9 g and
# 9.7 ms (docs/validation.md).

assert peak > 0.0 and np.all(np.isfinite(a))
assert abs(hist["v"][-1]) < V0
