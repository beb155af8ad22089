"""A two-way coupled run with agglomerating particles on 2 MPI ranks against the same run in one
process (issue: distributed runs with MPI).

The particles: 48 pairs of spheres, every other pair touching (overlap 0.1 % of the radius) and
the others 2 % of the radius apart, a third of them across each of the two planes where the
ranks' slabs meet (x = 0 and x = pi at 16^3 on 2 ranks), in a forced 16^3 flow whose shear
brings pairs into contact.
On the ranks the fields are slabs and the particles are decomposed in the same slabs: each rank
steps, interpolates and spreads the particles whose centres its slab holds, against ghost
copies of its neighbours' (backends/mpi_stepper.py).

Measures (50 fluid steps):
- the two-way momentum identity on the ranks: fluid plus particle momentum constant to 1e-12
  of the particle momentum's scale (round-off of the spreading sums; 2e-15 seen);
- the contact events the same as in one process, exactly: contacts and bonds counted at each
  sample and the agglomerates (the ranks' round-off, 1e-16 relative, does not move a contact
  decision over 50 steps here);
- fluid and particle states equal to 1e-10 of their largest entry (round-off grown over 50
  steps of a chaotic particle system; 1e-16 for u_hat, 4e-16 for x, 2e-14 to 3e-14 for v and
  omega seen);
- a checkpoint of the ranks resumes in one process and ends where the ranks' run ends, and one
  of one process resumes on the ranks and ends where the process ends (to 1e-10 as above); one
  of the ranks resumed on as many ranks ends with the same bits as the run that went straight
  through;
- with weak adhesion in stronger turbulence, bonds across the rank boundaries break, and the
  contact events are still those of one process exactly.
"""
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

from test_mpi_fluid import mpiexec_or_skip, run_env
from turbagg.io.h5 import read_timeseries

CASE = """
description = "touching pairs in 16^3 forced turbulence"
[fluid]
n = 16
nu = 0.02
dt = 0.01
init = "random"
seed = 2
init_energy = 0.3
init_k_peak = 2.0
[forcing]
power = 0.05
k_f = 2.5
[particles]
layout = "file"
init = "{pairs}"
radius = 0.1
density = 10.0
[contact]
surface_energy = 0.5
[coupling]
mode = "two-way"
[time]
t_end = 0.5
particle_substeps = 5
collision_substeps = 10
[output]
interval = 0.05
spectrum_interval = 0.25
snapshot_interval = 0.25
checkpoint_interval = 0.25
progress = false
"""


def pairs_csv(path, n_pairs=48, radius=0.1, seed=3):
    """Touching pairs: a third across x = 0, a third across x = pi, a third anywhere."""
    rng = np.random.default_rng(seed)
    rows = []
    while len(rows) < 2 * n_pairs:
        c = rng.uniform(0.0, 2 * np.pi, 3)
        c[0] = (0.0, np.pi, c[0])[(len(rows) // 2) % 3]
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        d[0] = abs(d[0]) + 0.5  # across the plane x = c[0]
        d /= np.linalg.norm(d)
        gap = 0.04 if (len(rows) // 2) % 2 else -0.001  # every other pair 2 % of r apart
        half = radius * (1 + gap / 2) * d
        pair = [np.mod(c - half, 2 * np.pi), np.mod(c + half, 2 * np.pi)]
        gaps = [np.abs((q - r + np.pi) % (2 * np.pi) - np.pi) for q in pair for r in rows]
        if all(np.linalg.norm(g) > 3 * radius for g in gaps):  # apart from the other pairs
            rows += pair
    x = np.array(rows)
    np.savetxt(path, np.column_stack([x, np.zeros_like(x)]), delimiter=",", header="x,y,z,vx,vy,vz",
               comments="")


def run(ranks, out, *args):
    cmd = [sys.executable, "-m", "turbagg", "run", *map(str, args), "--quiet"]
    if ranks > 1:
        cmd = [mpiexec_or_skip(), "-n", str(ranks)] + cmd
    done = subprocess.run(cmd + (["--out", str(out)] if "--resume" not in args else []), env=run_env(),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"{' '.join(cmd)} failed:\n{done.stdout}\n{done.stderr}"


def final(out):
    with h5py.File(out / "checkpoint.h5") as f:
        return {k: f[k][()] for k in ("fluid/u_hat", "particles/x", "particles/v", "particles/omega")}


def test_two_ranks_couple_as_one_process(tmp_path):
    mpiexec_or_skip()
    pairs_csv(tmp_path / "pairs.csv")
    case = tmp_path / "pairs.toml"
    case.write_text(CASE.format(pairs=tmp_path / "pairs.csv"))
    run(1, tmp_path / "one", case)
    run(2, tmp_path / "two", case)
    a, b = read_timeseries(tmp_path / "one" / "run.h5"), read_timeseries(tmp_path / "two" / "run.h5")

    total = np.asarray(b["momentum_fluid"]) + np.asarray(b["momentum_particles"])
    assert np.abs(total - total[0]).max() <= 1e-12 * np.abs(b["momentum_particles"]).max()
    assert a["n_contacts"][0] > 0 and a["n_contacts"][-1] > a["n_contacts"][0]  # touching pairs, then pairs meeting
    for key in ("n_contacts", "n_bonded", "n_agglomerates"):
        np.testing.assert_array_equal(b[key], a[key], err_msg=key)

    for key, value in final(tmp_path / "one").items():
        scale = np.abs(value).max()
        assert np.abs(final(tmp_path / "two")[key] - value).max() <= 1e-10 * scale, key

    # the ranks' checkpoint at t = 0.25 resumes in one process and ends where the ranks ended
    moved, cut = tmp_path / "moved", tmp_path / "cut"
    run(2, moved, case, "--set", "time.t_end=0.25")
    shutil.copytree(moved, cut)
    run(1, moved, "--resume", moved, "--set", "time.t_end=0.5")
    # resumed on as many ranks, the same steps bit for bit (the particles migrate to the owners
    # of their centres before each checkpoint, as a resumed run has them)
    run(2, cut, "--resume", cut, "--set", "time.t_end=0.5")
    for key, value in final(tmp_path / "two").items():
        np.testing.assert_array_equal(final(cut)[key], value, err_msg=f"cut: {key}")
    spread = tmp_path / "spread"
    run(1, spread, case, "--set", "time.t_end=0.25")
    run(2, spread, "--resume", spread, "--set", "time.t_end=0.5")
    for resumed, straight in ((moved, "two"), (spread, "one")):
        for key, value in final(tmp_path / straight).items():
            scale = np.abs(value).max()
            assert np.abs(final(resumed)[key] - value).max() <= 1e-10 * scale, (resumed.name, key)


def test_too_many_ranks_for_the_stencil_is_one_clear_error(tmp_path):
    """At 8^3 on 4 ranks each holds 2 planes, fewer than the 3 that the lagrange4 stencil reaches
    into the next slab: every rank stops with the same error (exit 2, said once), none waits."""
    cmd = [mpiexec_or_skip(), "-n", "4", sys.executable, "-m", "turbagg", "run", "demo", "--out", str(tmp_path / "r"),
           "--quiet", "--set", "fluid.n=8", "--set", "fluid.spinup=0", "--set", "time.t_end=0.04",
           "--set", "coupling.interpolation=lagrange4", "--set", "particles.n_per_side=4",
           "--set", "particles.radius=0.05"]
    done = subprocess.run(cmd, env=run_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("the lagrange4 interpolation reaches 3 grid planes into a neighbouring MPI rank's slab, "
                             "but a rank holds 2") == 1, done.stderr


def test_bonds_across_the_rank_boundaries_break_as_in_one_process(tmp_path):
    """Weak adhesion (surface energy 0.005 instead of 0.5) in stronger turbulence (forcing power
    2 instead of 0.05, dt 0.005) to t = 1: the shear breaks most of the bonds that formed, among
    them bonds of pairs placed across the planes where the ranks' slabs meet (x = 0 and pi). The
    bonds, contacts and agglomerates at every sample are those of one process, exactly (the
    ranks' round-off, 4e-13 of the particle velocities at t = 1 seen, moves no contact
    decision here), and the momentum identity holds to 1e-12 as above."""
    mpiexec_or_skip()
    pairs_csv(tmp_path / "pairs.csv")
    case = tmp_path / "pairs.toml"
    case.write_text(CASE.format(pairs=tmp_path / "pairs.csv"))
    weak = ("--set", "contact.surface_energy=0.005", "--set", "forcing.power=2.0", "--set", "fluid.dt=0.005",
            "--set", "time.t_end=1.0")
    run(1, tmp_path / "one", case, *weak)
    run(2, tmp_path / "two", case, *weak)
    a, b = read_timeseries(tmp_path / "one" / "run.h5"), read_timeseries(tmp_path / "two" / "run.h5")
    for key in ("n_contacts", "n_bonded", "n_agglomerates"):
        np.testing.assert_array_equal(b[key], a[key], err_msg=key)
    total = np.asarray(b["momentum_fluid"]) + np.asarray(b["momentum_particles"])
    assert np.abs(total - total[0]).max() <= 1e-12 * np.abs(b["momentum_particles"]).max()
    with h5py.File(tmp_path / "two" / "run.h5") as f:
        snaps = [f["snapshots"][k] for k in sorted(f["snapshots"])]
        formed = {tuple(p) for p in snaps[1]["contacts"][()]}  # t = 0.25: the bonds of the first contacts
        broken = formed - {tuple(p) for p in snaps[-1]["contacts"][()]}
    assert len(broken) >= len(formed) // 3, (formed, broken)
    across = {(i // 2) % 3 for i, _ in broken}  # pairs_csv: pair k across x = 0 (k % 3 = 0) or pi (1)
    assert {0, 1} <= across, broken


def test_particles_start_at_rest_on_the_ranks_as_in_one_process(tmp_path):
    """``coupling.initial_velocity = "rest"`` with a particle file that gives velocities: the
    particles start at rest on the ranks as in one process (their kinetic energy at t = 0 is
    exactly 0), and the runs end to the 1e-10 above."""
    mpiexec_or_skip()
    pairs_csv(tmp_path / "pairs.csv")
    rows = np.loadtxt(tmp_path / "pairs.csv", delimiter=",", skiprows=1)
    rows[:, 3:] = np.random.default_rng(5).normal(scale=0.1, size=(len(rows), 3))
    np.savetxt(tmp_path / "pairs.csv", rows, delimiter=",", header="x,y,z,vx,vy,vz", comments="")
    case = tmp_path / "pairs.toml"
    case.write_text(CASE.format(pairs=tmp_path / "pairs.csv"))
    rest = ("--set", "coupling.initial_velocity=rest", "--set", "time.t_end=0.25")
    run(1, tmp_path / "one", case, *rest)
    run(2, tmp_path / "two", case, *rest)
    a, b = read_timeseries(tmp_path / "one" / "run.h5"), read_timeseries(tmp_path / "two" / "run.h5")
    assert a["kinetic_energy"][0] == 0.0 and b["kinetic_energy"][0] == 0.0, (a["kinetic_energy"][0],
                                                                             b["kinetic_energy"][0])
    for key, value in final(tmp_path / "one").items():
        scale = np.abs(value).max()
        assert np.abs(final(tmp_path / "two")[key] - value).max() <= 1e-10 * scale, key
