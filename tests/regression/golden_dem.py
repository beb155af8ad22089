"""Golden end state of a short adhesive DEM run in which contacts form, break and roll.

Two small agglomerates collide off-centre while three single particles hit them (the set-up is
:func:`initial_state`): a bonded 2x2x2 cube at rest, a spinning bonded 4-particle chain thrown at
it, a slow spinning sphere that is captured and rolls on the cube, a fast one that knocks into
the chain, and one that pushes the cube from the other side. Full contact law: JKR (break at
-delta_c), Tsuji damping, sliding, rolling and twisting resistance, the paper's material
(E_eff = 1e6, gamma = 0.2, mu_f = 0.3, theta_crit = 0.01, e = 0) and collision step.

The regression test compares against ``data/dem_clusters_short.json``; regenerate it only on
purpose, after a change that is meant to alter the numbers (e.g. of the contact law), with

    python tests/regression/golden_dem.py

and say why in the commit message.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "data" / "dem_clusters_short.json"

RADIUS, DENSITY, BOX = 0.02, 10.0, 0.5
#: the paper's material (physics.md 2.2): E_p = 1.82e6 gives E_eff = 1e6
MATERIAL = dict(young_modulus=1.82e6, poisson=0.3, surface_energy=0.2, friction=0.3,
                restitution=0.0, rolling_angle_crit=0.01)
MODELS = dict(normal="jkr", damping="tsuji", sliding="marshall", rolling="marshall",
              twisting="marshall")
DT = 1.25e-5            # the paper's collision step Delta t_c
V_IMPACT = 2.5          # above the fastest impact below (about 2.2): DEMSystem checks DT with it
CHUNK, N_CHUNKS = 10, 400  # 4000 steps (t = 0.05) in calls of 10 steps; bonds sampled per call
#: what the stored file was made with (the test refuses data made otherwise)
SETTINGS = dict(radius=RADIUS, density=DENSITY, box=BOX, material=MATERIAL, models=MODELS,
                jkr_break="delta_c", lever_arm="contact_point", dt=DT, v_impact=V_IMPACT,
                chunk=CHUNK,
                n_chunks=N_CHUNKS)


def _equilibrium_overlap():
    """1.2114 delta_c (physics.md 2.2: JKR equilibrium, a = a0), from the formulas."""
    r_eff = RADIUS / 2
    e_eff = MATERIAL["young_modulus"] / (2 * (1 - MATERIAL["poisson"] ** 2))
    gamma = MATERIAL["surface_energy"]
    a0 = (9 * math.pi * gamma * r_eff ** 2 / e_eff) ** (1 / 3)
    return 1.2114 * a0 ** 2 / (2 * 6 ** (1 / 3) * r_eff)


def initial_state():
    """The 15 particles (no random numbers: the state is fixed by this function alone)."""
    from turbagg.particles.state import ParticleState

    r = RADIUS
    h = 2 * r - _equilibrium_overlap()  # bonded neighbours sit at the JKR equilibrium
    c_a = np.array([0.25, 0.25, 0.25])
    x, v, w = [], [], []
    # cube A: 2x2x2, bonded, at rest
    for i in (-0.5, 0.5):
        for j in (-0.5, 0.5):
            for k in (-0.5, 0.5):
                x.append(c_a + h * np.array([i, j, k]))
                v.append([0.0, 0.0, 0.0])
                w.append([0.0, 0.0, 0.0])
    # chain B: 4 bonded along y, thrown at A along -x, offset in y, spinning rigidly about z
    c_b = np.array([c_a[0] + h / 2 + r + 0.002 + r, c_a[1] + 0.01, c_a[2]])
    u_b, spin_b = 1.5, 10.0
    for k in range(4):
        dy = (k - 1.5) * h
        x.append(c_b + np.array([0.0, dy, 0.0]))
        v.append([-u_b - spin_b * dy, 0.0, 0.0])  # V + Omega z x (0, dy, 0)
        w.append([0.0, 0.0, spin_b])
    top = c_a + h / 2  # A's (+, +, +) particle
    # S1: slow (captured) onto A's top particle, spinning about y: it rolls there
    x.append(top + np.array([0.005, 0.0, 2 * r + 0.0005]))
    v.append([0.0, 0.0, -0.1])
    w.append([0.0, 20.0, 0.0])
    # S2: fast, from -y into the chain's lowest particle
    low = x[8]
    x.append(low + np.array([0.008, -(2 * r + 0.001), 0.0]))
    v.append([-0.2, 2.0, 0.0])
    w.append([0.0, 0.0, 0.0])
    # S3: from -x into A's (-, -, -) face, spinning about z
    x.append(c_a + np.array([-h / 2 - 2 * r - 0.001, -h / 2 + 0.005, -h / 2]))
    v.append([1.0, 0.0, 0.0])
    w.append([0.0, 0.0, -10.0])
    n = len(x)
    return ParticleState(np.array(x), np.array(v), np.array(w), np.full(n, r),
                         np.full(n, DENSITY), BOX)


def run(state=None) -> dict:
    """Run the set-up (or ``state``) for N_CHUNKS calls of CHUNK steps. Returns JSON-ready
    lists: the end state (x, image, v, omega); the pair list's keys (i N + j) with the history
    rows and the per-pair force on i and torques on i and j of the last force evaluation; the
    pairs whose bond formed or broke during the run (pair keys; the pairs overlapping at the
    start are the initial bonds), and per call the bond counts, the largest spring
    displacements and the kinetic energy."""
    from turbagg.particles.material import Material
    from turbagg.particles.system import DEMSystem

    state = initial_state() if state is None else state
    sysm = DEMSystem(state, Material(**MATERIAL), models=MODELS, jkr_break="delta_c",
                     lever_arm="contact_point", dt=DT, v_impact=V_IMPACT)
    cs = sysm.contacts

    def bonded():
        return set(cs.nlist.keys[cs.hist[:, 8] != 0.0].tolist())

    # pairs overlapping at the start: bonded by the first force evaluation
    d = state.x[cs.nlist.pj] - state.x[cs.nlist.pi]
    d -= state.box * np.floor(d / state.box + 0.5)
    touching = 2 * RADIUS - np.sqrt((d * d).sum(axis=1)) > 0
    prev = set(cs.nlist.keys[touching].tolist())
    n_bonded0 = len(prev)
    formed, broken = set(), set()
    n_formed = n_broken = 0
    series = {"n_bonded": [], "n_formed": [], "n_broken": [], "max_xi_s": [], "max_xi_r": [],
              "max_xi_t": [], "e_kin": []}
    for _ in range(N_CHUNKS):
        sysm.step(DT, CHUNK)
        now = bonded()
        new, gone = now - prev, prev - now
        n_formed += len(new)
        n_broken += len(gone)
        formed |= new
        broken |= gone
        prev = now
        series["n_bonded"].append(len(now))
        series["n_formed"].append(n_formed)
        series["n_broken"].append(n_broken)
        # largest sliding, rolling and twisting spring displacements (history columns)
        series["max_xi_s"].append(float(np.linalg.norm(cs.hist[:, 0:3], axis=1).max(initial=0)))
        series["max_xi_r"].append(float(np.linalg.norm(cs.hist[:, 3:6], axis=1).max(initial=0)))
        series["max_xi_t"].append(float(np.abs(cs.hist[:, 6]).max(initial=0)))
        series["e_kin"].append(sum(sysm.kinetic_energy()))
    s = state
    return {
        "t": sysm.time, "n_steps": sysm.n_steps, "n_bonded_initial": n_bonded0,
        "pairs_formed": sorted(formed), "pairs_broken": sorted(broken), "series": series,
        "x": s.x.tolist(), "image": s.image.tolist(), "v": s.v.tolist(),
        "omega": s.omega.tolist(),
        "pair_keys": cs.nlist.keys.tolist(), "hist": cs.hist.tolist(),
        "f_pair": cs.f_pair.tolist(), "ti_pair": cs.ti_pair.tolist(),
        "tj_pair": cs.tj_pair.tolist(),
    }


if __name__ == "__main__":
    data = run()
    DATA.parent.mkdir(parents=True, exist_ok=True)
    DATA.write_text(json.dumps({"settings": SETTINGS, "run": data}, indent=0) + "\n")
    print(f"wrote {DATA} ({DATA.stat().st_size / 1024:.1f} kB): {data['n_bonded_initial']} "
          f"bonds at start, {len(data['pairs_formed'])} pairs formed, "
          f"{len(data['pairs_broken'])} broken, {data['series']['n_bonded'][-1]} at the end",
          file=sys.stderr)
