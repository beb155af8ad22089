"""DEM throughput benchmark: contact and particle updates per second on 1 and 2 threads.

Systems (paper units, r = 0.02, rho_p = 10, E_eff = 1e6, gamma = 0.2, full contact law
jkr + tsuji + marshall sliding/rolling/twisting, dt = 1.25e-5):

* ``dilute``: 36^3 = 46,656 particles on a lattice in a 2 pi box (phi = 0.0063), Gaussian
  velocities with standard deviation ``velocity_std`` (default 0.27, about u0 of the paper).
* ``agglomerated``: a diluted simple cubic lattice (simple_cubic_bonded): 43^3 sites at spacing
  2r - 1.2114 delta_c (every neighbour pair at the JKR equilibrium overlap, i.e. bonded), of which
  46,656 are kept at random: phi = 0.31, about 1.76 bonded contacts per particle (82k contacts),
  small random velocities (0.01) so contacts load and unload.
* scaling N -> 8N: the same two systems with 2x the lattice per side in a 2x larger box (same phi).

Contact updates/s = (pairs in contact) x steps / s; particle updates/s = N x steps / s.
"""
import math
import time

import numba
import numpy as np

from ..particles.initial import lattice, simple_cubic_bonded, volume_fraction
from ..particles.material import Material, contact_scales
from ..particles.system import DEMSystem

RADIUS, DENSITY, DT = 0.02, 10.0, 1.25e-5
MATERIAL = Material(young_modulus=2 * (1 - 0.3 ** 2) * 1.0e6, surface_energy=0.2)


def make_system(kind, scale=1, velocity_std=0.27, seed=0):
    """The benchmark systems; ``scale`` multiplies the particles per side (N -> scale^3 N)."""
    if kind == "dilute":
        st = lattice(36 * scale, 2 * math.pi * scale, RADIUS, DENSITY, velocity_std, seed)
    elif kind == "agglomerated":
        m = 4 / 3 * math.pi * DENSITY * RADIUS ** 3
        d_c = contact_scales(MATERIAL, RADIUS, RADIUS, m, m).delta_c
        st = simple_cubic_bonded(43 * scale, RADIUS, 1.2114 * d_c, 46656 * scale ** 3, DENSITY,
                                 seed, velocity_std=0.01)
    else:
        raise ValueError(f"unknown benchmark system {kind!r}")
    return DEMSystem(st, MATERIAL, dt=DT, v_impact=1.0)


def time_steps(system, steps, repeats=3, chunk=None):
    """Best wall time per step over ``repeats`` runs of ``steps`` steps (after a warm-up)."""
    chunk = steps if chunk is None else chunk
    system.step(DT, 2)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps // chunk):
            system.step(DT, chunk)
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def bench_dem(threads=(1, 2), steps=None, scaling=True, systems=("dilute", "agglomerated")):
    """Run the benchmark; returns a dict of results per system and thread count:
    step_s, steps_per_s, contact_updates_per_s, particle_updates_per_s, n, contacts, phi, and
    the scaling ratio time(8N)/time(N) at the largest thread count."""
    steps = steps or {"dilute": 200, "agglomerated": 40}
    out = {"threads_available": numba.config.NUMBA_NUM_THREADS, "systems": {}}
    nt0 = numba.get_num_threads()
    try:
        for kind in systems:
            s = make_system(kind)
            res = {"n": s.state.n, "phi": volume_fraction(s.state)}
            for nt in threads:
                numba.set_num_threads(nt)
                t = time_steps(s, steps[kind])
                c = s.n_bonded()
                res[f"threads_{nt}"] = {
                    "step_s": t, "steps_per_s": 1.0 / t, "contacts": c,
                    "contact_updates_per_s": c / t, "particle_updates_per_s": s.state.n / t}
            if scaling:
                nt = max(threads)
                numba.set_num_threads(nt)
                big = make_system(kind, scale=2)
                tb = time_steps(big, max(steps[kind] // 4, 5), repeats=2)
                res["scaling"] = {"threads": nt, "n_big": big.state.n, "step_s_big": tb,
                                  "ratio_8n": tb / res[f"threads_{nt}"]["step_s"]}
                del big
            out["systems"][kind] = res
    finally:
        numba.set_num_threads(nt0)
    return out


def _table(res):
    rows = ["| system | N | phi | threads | steps/s | contacts | contact upd/s | particle upd/s |",
            "|---|---|---|---|---|---|---|---|"]
    for kind, r in res["systems"].items():
        for key, v in r.items():
            if key.startswith("threads_"):
                rows.append(f"| {kind} | {r['n']} | {r['phi']:.4f} | {key[8:]} | "
                            f"{v['steps_per_s']:.1f} | {v['contacts']} | "
                            f"{v['contact_updates_per_s']:.3g} | "
                            f"{v['particle_updates_per_s']:.3g} |")
    for kind, r in res["systems"].items():
        if "scaling" in r:
            sc = r["scaling"]
            rows.append(f"\n{kind}: N = {r['n']} -> {sc['n_big']}: time ratio "
                        f"{sc['ratio_8n']:.2f} (threads {sc['threads']})")
    return "\n".join(rows)


if __name__ == "__main__":
    import argparse
    import json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--no-scaling", action="store_true")
    ap.add_argument("--json")
    a = ap.parse_args()
    r = bench_dem(threads=tuple(a.threads), scaling=not a.no_scaling)
    print(_table(r))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(r, fh, indent=2)
