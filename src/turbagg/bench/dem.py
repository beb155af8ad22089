"""DEM throughput benchmark: contact and particle updates per second on 1 and 2 threads, or on
MPI ranks with the particles decomposed in space (:func:`bench_dem_ranks`).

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

Optional LAMMPS comparison (:func:`run_lammps`): the same states run with ``pair_style
granular`` (the closest law LAMMPS accepts, :data:`LAMMPS_LAW`) on 1 and 2 MPI ranks, if the
``lammps`` module imports (``pip install 'lammps[mpi]'``); otherwise the result says why it was
skipped.
"""
import math
import os
import re
import shutil
import subprocess
import tempfile
import time

import numba
import numpy as np

from ..particles.contact.damping import tsuji_alpha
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


# -- LAMMPS side by side (optional) -----------------------------------------------------------
# The closest LAMMPS 2025 GRANULAR law: it refuses tsuji damping with jkr, so damping is
# viscoelastic (eta_n = eta_n0 a m_eff, eta_n0 set to match the Tsuji coefficient at a = a0),
# tangential mindlin (k_t = 8 G a, x_gamma_t = 1, mu = 0.3), rolling sds (k_roll = 4 F_c / R,
# torque limit 4 F_c theta_crit R at 2 F_c: mu_roll = 2 theta_crit), twisting marshall. Same
# positions, velocities, radii, density, E, Poisson ratio, surface energy (per surface) and dt.
LAMMPS_LAW = ("jkr {e_p:.17g} {eta_n0:.17g} {poisson:.17g} {gamma:.17g} damping viscoelastic "
              "tangential mindlin NULL 1.0 {mu:.17g} rolling sds {k_roll:.17g} 0.0 "
              "{mu_roll:.17g} twisting marshall")
_LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps")


def lammps_available():
    """(True, launcher info) if the lammps module imports and an ``lmp`` executable and
    ``mpiexec`` are found; else (False, reason). Nothing falls back: the reason goes to the
    JSON."""
    try:
        import lammps  # noqa: F401
    except Exception as exc:  # ImportError, or a broken shared library
        return False, f"lammps module does not import: {exc!r} (pip install 'lammps[mpi]')"
    lmp, mpiexec = shutil.which("lmp"), shutil.which("mpiexec")
    if lmp is None or mpiexec is None:
        return False, f"lammps imports but lmp={lmp!r}, mpiexec={mpiexec!r} not both on PATH"
    return True, {"lmp": lmp, "mpiexec": mpiexec}


def write_lammps_data(path, state):
    """LAMMPS data file (atom_style sphere: id type diameter density x y z; Velocities with
    the rotation rates) of a turbagg ParticleState."""
    n = state.n
    with open(path, "w") as fh:
        fh.write(f"turbagg benchmark state\n\n{n} atoms\n1 atom types\n\n")
        fh.write(f"0 {state.box:.17g} xlo xhi\n0 {state.box:.17g} ylo yhi\n"
                 f"0 {state.box:.17g} zlo zhi\n\nAtoms # sphere\n\n")
        rows = np.column_stack([np.arange(1, n + 1), np.ones(n), 2 * state.radius,
                                state.density, state.x])
        np.savetxt(fh, rows, fmt=["%d", "%d"] + ["%.17g"] * 5)
        fh.write("\nVelocities\n\n")
        np.savetxt(fh, np.column_stack([np.arange(1, n + 1), state.v, state.omega]),
                   fmt=["%d"] + ["%.17g"] * 6)


def lammps_input(data_file, material, radius, density, dt, skin, warmup, steps):
    """LAMMPS input script for :data:`LAMMPS_LAW` on ``data_file`` (a warm-up run, then the
    timed run whose "Loop time" is parsed)."""
    m = 4.0 / 3.0 * math.pi * density * radius ** 3
    sc = contact_scales(material, radius, radius, m, m)
    alpha = tsuji_alpha(material.restitution)
    eta_tsuji = alpha * math.sqrt(2.0 * sc.m_eff * 4.0 / 3.0 * sc.e_eff * sc.a0)
    law = LAMMPS_LAW.format(e_p=material.young_modulus, poisson=material.poisson,
                            gamma=material.surface_energy, mu=material.friction,
                            eta_n0=eta_tsuji / (sc.a0 * sc.m_eff), k_roll=4.0 * sc.f_c / sc.r_eff,
                            mu_roll=2.0 * material.rolling_angle_crit)
    return "\n".join([
        "units lj", "atom_style sphere", "atom_modify map array", "boundary p p p",
        "comm_modify vel yes", f"read_data {data_file}", f"neighbor {skin:.17g} bin",
        "neigh_modify delay 0 every 1 check yes", "pair_style granular",
        f"pair_coeff * * {law}", "fix 1 all nve/sphere", f"timestep {dt:.17g}",
        "compute nc all contact/atom", "compute snc all reduce sum c_nc",
        "thermo_style custom step c_snc", "thermo_modify norm no", "thermo 1000000",
        f"run {warmup}", f"run {steps}",
        ""])


def run_lammps(system, ranks, steps, warmup=20, launcher=None, timeout=1800):
    """Time ``steps`` LAMMPS steps of the state of a turbagg DEMSystem on ``ranks`` MPI ranks.
    Returns {"step_s", "steps_per_s", "ranks", "command"}; raises RuntimeError on failure."""
    st = system.state
    with tempfile.TemporaryDirectory(prefix="turbagg_lmp_") as tmp:
        data = os.path.join(tmp, "state.data")
        write_lammps_data(data, st)
        inp = os.path.join(tmp, "in.dem")
        with open(inp, "w") as fh:
            fh.write(lammps_input(data, system.law.material, float(st.radius.max()),
                                  float(st.density.max()), DT, system.contacts.skin, warmup,
                                  steps))
        env = dict(os.environ, OMP_NUM_THREADS="1", OMPI_ALLOW_RUN_AS_ROOT="1",
                   OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
        cmd = [launcher["mpiexec"], "-n", str(ranks), launcher["lmp"], "-in", inp, "-log",
               "none", "-echo", "none"]
        out = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True,
                             timeout=timeout)
        loops = _LOOP.findall(out.stdout)
        if out.returncode != 0 or len(loops) < 2:
            raise RuntimeError(f"LAMMPS failed (rc {out.returncode}): "
                               f"{(out.stdout + out.stderr)[-2000:]}")
        t, procs, n = float(loops[-1][0]), int(loops[-1][1]), int(loops[-1][2])
        # thermo line "step c_snc" just before the last Loop line: overlapping pairs x 2
        thermo = re.findall(r"^\s*(\d+)\s+([0-9.eE+-]+)\s*$", out.stdout, re.M)
        touching = int(round(float(thermo[-1][1]) / 2)) if thermo else None
    return {"step_s": t / n, "steps_per_s": n / t, "ranks": procs, "steps": n,
            "overlapping_pairs": touching, "command": "mpiexec -n R lmp -in in.dem"}


def bench_dem(threads=(1, 2), steps=None, scaling=True, systems=("dilute", "agglomerated"),
              lammps=True, lammps_steps=None):
    """Run the benchmark; returns a dict of results per system and thread count:
    step_s, steps_per_s, contact_updates_per_s, particle_updates_per_s, n, contacts, phi, and
    the scaling ratio time(8N)/time(N) at the largest thread count.

    ``lammps``: also time LAMMPS (:func:`run_lammps`, MPI ranks = thread counts) on the same
    states, adding lammps_step_s, lammps_steps_per_s, lammps_contact_updates_per_s (with the
    turbagg contact count) and lammps_particle_updates_per_s per thread count; if LAMMPS is
    not available, out["lammps"] = {"skipped": reason}."""
    steps = steps or {"dilute": 200, "agglomerated": 40}
    lammps_steps = lammps_steps or {"dilute": 1000, "agglomerated": 100}
    out = {"threads_available": numba.config.NUMBA_NUM_THREADS,
           "threading_layer": numba.config.THREADING_LAYER, "load_avg_start": os.getloadavg(),
           "systems": {}}
    launcher = None
    if lammps:
        ok, info = lammps_available()
        if ok:
            launcher = info
            out["lammps"] = {"ran": True, "law": LAMMPS_LAW.split(" ", 1)[0] + " ...",
                             **info}
        else:
            out["lammps"] = {"skipped": info}
    else:
        out["lammps"] = {"skipped": "lammps=False (--no-lammps)"}
    nt0 = numba.get_num_threads()
    try:
        for kind in systems:
            s = make_system(kind)
            res = {"n": s.state.n, "phi": volume_fraction(s.state), "skin": s.contacts.skin}
            if launcher is not None:  # LAMMPS starts from the very state turbagg starts from
                lmp = {nt: run_lammps(s, nt, lammps_steps[kind], launcher=launcher)
                       for nt in threads}
            for nt in threads:
                numba.set_num_threads(nt)
                t = time_steps(s, steps[kind])
                c = s.n_bonded()
                r = {"step_s": t, "steps_per_s": 1.0 / t, "contacts": c,
                     "contact_updates_per_s": c / t, "particle_updates_per_s": s.state.n / t}
                if launcher is not None:
                    lt = lmp[nt]["step_s"]
                    r.update(lammps_step_s=lt, lammps_steps_per_s=1.0 / lt,
                             lammps_contact_updates_per_s=c / lt,
                             lammps_particle_updates_per_s=s.state.n / lt,
                             lammps_overlapping_pairs=lmp[nt]["overlapping_pairs"])
                res[f"threads_{nt}"] = r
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
    out["load_avg_end"] = os.getloadavg()
    return out


def bench_dem_ranks(comm, steps=None, repeats=3, systems=("dilute", "agglomerated")):
    """The benchmark's systems on the MPI ranks of ``comm``, decomposed in space
    (:class:`turbagg.backends.mpi_dem.DistributedDEM`), and, in the same run, the serial system
    on rank 0 alone at one thread (the other ranks wait): the best wall time per step of each
    (over ``repeats`` runs of ``steps`` steps; on the ranks the slowest rank's), their ratio, and
    the particles and ghosts each rank holds. Every rank returns the same dict."""
    from ..backends.mpi_dem import DistributedDEM

    steps = steps or {"dilute": 200, "agglomerated": 40}
    rank, size = comm.Get_rank(), comm.Get_size()
    out = {"ranks": size, "threads_per_rank": numba.get_num_threads(), "load_avg_start": os.getloadavg(),
           "systems": {}}
    for kind in systems:
        serial = make_system(kind)
        ranks = DistributedDEM(comm, make_system(kind))
        ranks.step(DT, 2)
        best = math.inf
        for _ in range(repeats):
            comm.Barrier()
            t0 = time.perf_counter()
            ranks.step(DT, steps[kind])
            best = min(best, comm.allreduce(time.perf_counter() - t0, op=_max()) / steps[kind])
        serial_s = None
        if rank == 0:
            serial_s = time_steps(serial, steps[kind], repeats=repeats)
        serial_s = comm.bcast(serial_s)
        out["systems"][kind] = {"n": serial.state.n, "contacts": ranks.n_bonded(), "step_s": best,
                                "serial_step_s": serial_s, "speedup": serial_s / best,
                                "owned_per_rank": comm.allgather(int(ranks.own_idx.size)),
                                "ghosts_per_rank": comm.allgather(ranks.ghosts.n)}
        del serial, ranks
    out["load_avg_end"] = os.getloadavg()
    return out


def _max():
    from mpi4py import MPI

    return MPI.MAX


def _ranks_table(res):
    rows = ["| system | N | ranks | step (ms) | serial, 1 thread (ms) | speed-up | particles per rank | ghosts per rank |",
            "|---|---|---|---|---|---|---|---|"]
    for kind, r in res["systems"].items():
        rows.append(f"| {kind} | {r['n']} | {res['ranks']} | {r['step_s'] * 1e3:.2f} | {r['serial_step_s'] * 1e3:.2f} | "
                    f"{r['speedup']:.2f} | {', '.join(map(str, r['owned_per_rank']))} | "
                    f"{', '.join(map(str, r['ghosts_per_rank']))} |")
    return "\n".join(rows)


def _table(res):
    rows = ["| system | N | phi | threads/ranks | steps/s | contacts | contact upd/s | "
            "particle upd/s | LAMMPS steps/s | LAMMPS contact upd/s |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for kind, r in res["systems"].items():
        for key, v in r.items():
            if key.startswith("threads_"):
                lmp = (f"{v['lammps_steps_per_s']:.1f} | {v['lammps_contact_updates_per_s']:.3g}"
                       if "lammps_step_s" in v else "- | -")
                rows.append(f"| {kind} | {r['n']} | {r['phi']:.4f} | {key[8:]} | "
                            f"{v['steps_per_s']:.1f} | {v['contacts']} | "
                            f"{v['contact_updates_per_s']:.3g} | "
                            f"{v['particle_updates_per_s']:.3g} | {lmp} |")
    for kind, r in res["systems"].items():
        if "scaling" in r:
            sc = r["scaling"]
            rows.append(f"\n{kind}: N = {r['n']} -> {sc['n_big']}: time ratio "
                        f"{sc['ratio_8n']:.2f} (threads {sc['threads']})")
    if "skipped" in res.get("lammps", {}):
        rows.append(f"\nLAMMPS skipped: {res['lammps']['skipped']}")
    return "\n".join(rows)


if __name__ == "__main__":
    import argparse
    import json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--no-scaling", action="store_true")
    ap.add_argument("--no-lammps", action="store_true")
    ap.add_argument("--systems", nargs="+", default=["dilute", "agglomerated"])
    ap.add_argument("--json")
    a = ap.parse_args()
    r = bench_dem(threads=tuple(a.threads), scaling=not a.no_scaling, systems=tuple(a.systems),
                  lammps=not a.no_lammps)
    print(_table(r))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(r, fh, indent=2)
