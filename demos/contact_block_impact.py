# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Symmetric impact of two steel blocks in 2D (thesis ch. 3.3.3)
#
# Two blocks of 50 x 20 SPH particles each, 1 cm high ($y$) and 0.4 cm thick in the impact
# direction $x$ (spacing $dp = 0.2$ mm, $h = 1.2\,dp$), fly at each other at
# $\pm v_0 = \pm 200$ m/s in plane strain. "The contact boundary particles in each body
# were initially spaced h apart, so the initial penetration was zero" (thesis): here the
# facing particles start $dp$ apart, the contact distance, so there is no force at
# $t = 0$. The steel is elastic-plastic (von Mises, thesis Table 5.2: $E = 210$ GPa,
# $\nu = 0.3$, $\sigma_y = 600$ MPa, $E_p = 1$ GPa, isotropic hardening, $\rho = 7850$
# kg/m$^3$). The contact is the potential of theory.md section 5 (smooth form, $n = 4$,
# $K = 0.05\rho c^2$ with $c$ the P-wave speed, as in the 1D bar impact). Monaghan's
# viscosity $\alpha = 0.5$, $\beta = 1$: the compression wave of $\approx \rho c v_0 = 9$
# GPa is a shock in the plastic steel.
#
# The compression reaches the free back faces after $0.4\text{ cm}/c \approx 0.7\,\mu$s,
# the release comes back to the contact line after about $1.4\,\mu$s; release waves from
# the top and bottom corners also run in. Checks (issue 5): the blocks separate (the
# facing particles end more than $dp$ apart and move apart) and no tensile stress develops
# at the contact line: the largest normal stress $\sigma_{xx}$ of the facing particle layer
# of each block (`--layers`), over the particles that have a partner of the other block
# within $dp$ (in contact), with and without the two particles next to each corner,
# against the peak compression. The quick mode is the same case (it takes seconds).
#
# Run: `python demos/contact_block_impact.py [--quick]`; output in
# `demos/out/contact_block_impact/`.

# +
import argparse
import json
from pathlib import Path

import numpy as np
from mpi4py import MPI

import fenics_sph as fs

parser = argparse.ArgumentParser(description="2D block impact (ch. 3.3.3)")
parser.add_argument("--quick", action="store_true")
parser.add_argument("--layers", type=int, default=1, help="particle layers checked")
parser.add_argument("--alpha", type=float, default=0.5)
parser.add_argument("--beta", type=float, default=1.0)
parser.add_argument("--K", type=float, default=0.05, help="K / (rho c^2)")
parser.add_argument("--out", default=str(Path(__file__).parent / "out" / "contact_block_impact"))
args, _ = parser.parse_known_args()
comm = MPI.COMM_WORLD
out = Path(args.out)

steel = fs.materials.presets.steel()
rho = steel.rho0
c = steel.c0
nx, ny, dp, v0, t_end = 20, 50, 0.2e-3, 200.0, 5e-6
LAYERS = args.layers
# -

# The blocks: the left one over $-0.4 < x < 0$ cm, the right one over $0 < x < 0.4$ cm.

# +
def block(x0, v, name):
    # kept whole on every rank (distribute=False): the contact-line layers below are
    # chosen once by row, and the profiles read every particle, also under mpirun
    return fs.particles.ParticleBody.box([x0, 0.0], [x0 + nx * dp, ny * dp], dp,
                                         material=steel, h_factor=1.2, velocity=[v, 0.0],
                                         name=name, alpha=args.alpha, beta=args.beta,
                                         distribute=False)


left, right = block(-nx * dp, v0, "left"), block(0.0, -v0, "right")
contact = fs.coupling.ContactPotential(K=args.K * rho * c ** 2, n=4)
sim = fs.Simulation([left, right], contact=contact)
sim.step()
e0 = sim.energies()["total"]
layer_l = left.x[:, 0] > -LAYERS * dp          # the layers at the contact line
layer_r = right.x[:, 0] < LAYERS * dp
hist = {"t": [], "sigma_contact_max": [], "sigma_min": [], "pairs": [], "v_rel": []}
peak, tens, tens_int, contact_end, seen = 0.0, -np.inf, -np.inf, None, False
while sim.t < t_end:
    sim.step()
    sxx = np.concatenate([left.stress[:, 0], right.stress[:, 0]])
    # layer particles with a partner of the other block within dp: those in contact
    xl, xr = left.x[layer_l], right.x[layer_r]
    dmin = np.sqrt(((xl[:, None, :] - xr[None, :, :]) ** 2).sum(-1))
    touching = np.concatenate([dmin.min(axis=1), dmin.min(axis=0)]) < dp
    s_all_layer = np.concatenate([left.stress[layer_l, 0], right.stress[layer_r, 0]])
    s_layer = np.where(touching, s_all_layer, -np.inf)
    ys = np.concatenate([xl[:, 1], xr[:, 1]])
    interior = (ys > 2.0 * dp) & (ys < (ny - 2) * dp)     # without two particles per corner
    tens_int = max(tens_int, np.where(interior, s_layer, -np.inf).max())
    peak = min(peak, sxx.min())
    if touching.any():
        seen = True
        contact_end = None
        if s_layer.max() > tens:
            tens = s_layer.max()
            xs_l = np.concatenate([left.x[layer_l], right.x[layer_r]])
            where_tens = (xs_l[np.argmax(s_layer)] / dp).tolist()
            t_tens = sim.t
    elif seen and contact_end is None:
        contact_end = sim.t
    v_rel = right.momentum()[0] / right.m.sum() - left.momentum()[0] / left.m.sum()
    for k, val in (("t", sim.t), ("sigma_contact_max", s_layer.max() if touching.any()
                                   else np.nan), ("sigma_min", sxx.min()),
                   ("pairs", contact.active_pairs), ("v_rel", v_rel)):
        hist[k].append(val)
en = sim.energies()
gap = float(right.x[layer_r, 0].min() - left.x[layer_l, 0].max())
results = {
    "separated": bool(contact.active_pairs == 0 and gap > dp and hist["v_rel"][-1] > 0.0),
    "gap_end_over_dp": gap / dp, "separation_speed_m_s": 0.5 * hist["v_rel"][-1],
    "contact_end_s": contact_end, "peak_compression_Pa": -peak,
    "contact_line_tension_over_peak": max(tens, 0.0) / -peak,
    "contact_line_max_normal_stress_Pa": tens,
    "contact_line_without_corners_tension_over_peak": max(tens_int, 0.0) / -peak,
    "contact_line_max_at_over_dp": where_tens, "contact_line_max_time_s": t_tens,
    "energy_change": (en["total"] - e0) / e0,
    "plastic_and_viscous_heat_over_energy": (en["internal"]) / e0,
    "steps": sim.step_count, "ranks": comm.size,
}
if comm.rank == 0:
    print(json.dumps(results, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(12, 4))
    t_us = np.array(hist["t"]) * 1e6
    ax[0].plot(t_us, np.array(hist["sigma_contact_max"]) / 1e9,
               label="max sigma_xx, contact layers")
    ax[0].plot(t_us, np.array(hist["sigma_min"]) / 1e9, label="min sigma_xx")
    ax[0].set(xlabel="t [us]", ylabel="stress [GPa]")
    ax[0].legend()
    for b in (left, right):
        sc = ax[1].scatter(b.x[:, 0] * 1e3, b.x[:, 1] * 1e3, c=b.pressure / 1e9, s=3,
                           cmap="coolwarm", vmin=-2, vmax=2)
    fig.colorbar(sc, ax=ax[1], label="p [GPa]")
    ax[1].set(xlabel="x [mm]", ylabel="y [mm]", title=f"t = {sim.t * 1e6:.1f} us",
              aspect="equal")
    fig.tight_layout()
    fig.savefig(out / "block_impact.png", dpi=110)
    plt.close("all")
    (out / "results.json").write_text(json.dumps(results, indent=2))
    print(f"plots and results.json in {out}")
# -

# The checks of issue 5. The blocks separate. The tension criterion is **not met yet**:
# while in contact, the contact-line particles reach a normal stress of +3.5% of the peak
# compression (318 MPa, at a corner particle at 0.48 us) and +1.9% away from the corners
# (measured with these settings; `--alpha`, `--beta`, `--K` change it little, see
# docs/validation.md). Up to 1.3 us, before the release waves return, the line is free of
# tension away from the corners; one block against an ideal mirror wall (ghost particles)
# shows 13% at the corner: the corner value is the SPH free corner, and the 1.9% arise
# while the layers unload. It is reported in results.json, not asserted.

assert results["separated"], results
