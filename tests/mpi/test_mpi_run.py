"""``mpiexec -n 2 turbagg run``: a whole fluid run and a run of particles alone on 2 ranks, their
files, and their checkpoints moving between 2 ranks and 1 (issue: distributed runs with MPI).

The run is the hit64 preset at 32^3 (forced turbulence), 100 steps to t = 1, checkpointed at
t = 0.5. Tolerances: the same 1e-12 of the largest entry as tests/mpi/test_mpi_fluid.py (the
ranks and the serial run differ in FFT round-off and the order of global sums only); a run
resumed on the ranks that wrote its checkpoint continues bit for bit (the distributed FFTs
plan without timing, so the same plans come back). The particle run is the dem-gas preset to
t = 0.5, checkpointed at t = 0.25, which is the serial run bit for bit on any number of ranks
(tests/mpi/test_mpi_dem.py says why).
"""
import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from test_mpi_fluid import RTOL, mpiexec_or_skip, run_env
from turbagg.io.h5 import read_timeseries

PRESET = ["hit64", "--set", "fluid.n=32", "--set", "output.checkpoint_interval=0.5", "--quiet"]


def turbagg(ranks: int, *args):
    """``turbagg ARGS`` in a new process, on ``ranks`` MPI ranks (plain, without mpiexec, for 1)."""
    cmd = [sys.executable, "-m", "turbagg", *map(str, args)]
    if ranks > 1:
        cmd = [mpiexec_or_skip(), "-n", str(ranks)] + cmd
    done = subprocess.run(cmd, env=run_env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"{' '.join(cmd)} failed:\n{done.stdout}\n{done.stderr}"
    return done


def run(ranks, out, t_end, resume_ranks=None, t_first=0.5, preset=PRESET):
    """A run of ``preset`` to ``t_end``; with ``resume_ranks``, to ``t_first`` on ``ranks`` ranks,
    then resumed on ``resume_ranks``."""
    if resume_ranks is None:
        return turbagg(ranks, "run", *preset, "--out", out, "--set", f"time.t_end={t_end}")
    turbagg(ranks, "run", *preset, "--out", out, "--set", f"time.t_end={t_first}")
    return turbagg(resume_ranks, "run", "--resume", out, "--set", f"time.t_end={t_end}")


def state(out):
    with h5py.File(out / "checkpoint.h5") as f:
        return {k: f[f"fluid/{k}"][...] for k in ("u_hat", "rhs_prev")}


def assert_close(a, b, what):
    scale = np.abs(b).max()
    assert np.abs(a - b).max() <= RTOL * scale, f"{what}: {np.abs(a - b).max() / scale:.3e} of its largest entry"


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    mpiexec_or_skip()
    out = tmp_path_factory.mktemp("serial") / "run"
    run(1, out, 1.0)
    return out


def test_a_run_on_two_ranks_writes_the_serial_run_files(serial, tmp_path):
    out = tmp_path / "ranks"
    done = run(2, out, 1.0)
    assert done.stdout.count("finished at t = 1") == 1  # one report, from rank 0
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in serial.iterdir())
    a, b = read_timeseries(out / "run.h5"), read_timeseries(serial / "run.h5")
    np.testing.assert_array_equal(a["t"], b["t"])
    for key in ("q", "epsilon", "power_in", "cfl", "re_lambda"):
        assert_close(a[key], b[key], key)
    for key, value in state(serial).items():
        assert_close(state(out)[key], value, key)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["finished"] and summary["steps"] == 100


@pytest.mark.parametrize("ranks, resume_ranks", [(2, 1), (1, 2)], ids=["2-to-1", "1-to-2"])
def test_a_checkpoint_resumes_on_another_number_of_ranks(serial, tmp_path, ranks, resume_ranks):
    out = tmp_path / "moved"
    run(ranks, out, 1.0, resume_ranks)
    for key, value in state(serial).items():
        assert_close(state(out)[key], value, key)
    ts = read_timeseries(out / "run.h5")
    np.testing.assert_array_equal(ts["t"], read_timeseries(serial / "run.h5")["t"])


def test_a_resume_on_the_same_ranks_continues_bit_for_bit(tmp_path):
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    run(2, straight, 1.0)
    run(2, resumed, 1.0, resume_ranks=2)
    for key, value in state(straight).items():
        np.testing.assert_array_equal(state(resumed)[key], value, err_msg=key)


DEM_PRESET = ["dem-gas", "--set", "output.checkpoint_interval=0.25", "--quiet"]


def dem_run(ranks, out, t_end, resume_ranks=None):
    """:func:`run` of the dem-gas preset (stopped at t = 0.25 when resumed)."""
    return run(ranks, out, t_end, resume_ranks, t_first=0.25, preset=DEM_PRESET)


def particles(out):
    with h5py.File(out / "checkpoint.h5") as f:
        return {k: f[f"particles/{k}"][...] for k in f["particles"]}


@pytest.fixture(scope="module")
def dem_serial(tmp_path_factory):
    mpiexec_or_skip()
    out = tmp_path_factory.mktemp("dem-serial") / "run"
    dem_run(1, out, 0.5)
    return out


def test_a_particle_run_on_two_ranks_writes_the_serial_checkpoint(dem_serial, tmp_path):
    """A run of particles alone on 2 ranks (decomposed in space, tests/mpi/test_mpi_dem.py)
    writes the serial run's checkpoint bit for bit, its counts exactly and its energies to
    round-off of the sums over the ranks, and reports once."""
    out = tmp_path / "ranks"
    done = dem_run(2, out, 0.5)
    assert done.stdout.count("finished at t = 0.5") == 1
    ours, serial = particles(out), particles(dem_serial)
    assert sorted(ours) == sorted(serial)
    for key, value in serial.items():
        np.testing.assert_array_equal(ours[key], value, err_msg=key)
    a, b = read_timeseries(out / "run.h5"), read_timeseries(dem_serial / "run.h5")
    for key in ("n_contacts", "n_bonded"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert b["n_bonded"][-1] > 0
    np.testing.assert_allclose(a["kinetic_energy"], b["kinetic_energy"], rtol=1e-12)


def in_contact(p):
    """The checkpoint's history rows that are not all zero, by key: a resumed run builds its
    list afresh, so it lists other pairs out of range (zero rows) than a run never stopped."""
    keep = np.any(p["history"] != 0.0, axis=1)
    return p["history_keys"][keep], p["history"][keep]


@pytest.mark.parametrize("ranks, resume_ranks", [(2, 1), (1, 2)], ids=["2-to-1", "1-to-2"])
def test_a_particle_checkpoint_resumes_on_another_number_of_ranks(dem_serial, tmp_path, ranks, resume_ranks):
    """Stopped at t = 0.25 and resumed on another number of ranks, the run ends with the
    particles of the serial run never stopped, bit for bit, and the same contacts' history."""
    out = tmp_path / "moved"
    dem_run(ranks, out, 0.5, resume_ranks)
    ours, serial = particles(out), particles(dem_serial)
    for key in ("x", "v", "omega", "image"):
        np.testing.assert_array_equal(ours[key], serial[key], err_msg=key)
    for a, b in zip(in_contact(ours), in_contact(serial)):
        np.testing.assert_array_equal(a, b)


def test_a_failed_write_stops_every_rank_with_one_message(tmp_path):
    """A write that fails on rank 0 (the run folder's parent is a file) raises the same error on
    both ranks: exit status 74 and the message once, instead of a rank left waiting."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    cmd = [mpiexec_or_skip(), "-n", "2", sys.executable, "-m", "turbagg", "run", "tgv", "--out", str(blocker / "r"),
           "--quiet", "--set", "time.t_end=0.1"]
    done = subprocess.run(cmd, env=run_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 74, done.stderr
    assert done.stderr.count("turbagg: output failed: could not write") == 1, done.stderr


def test_ctrl_c_stops_every_rank_at_one_step_and_the_run_resumes(tmp_path):
    """Ctrl-C reaches both ranks (the launcher passes it on); they stop at the same step with a
    checkpoint (exit 130, one message), and the resumed run ends with the bits of a run that was
    never stopped.

    The interrupted run is set to t_end = 1000 (about 100,000 steps, minutes), so it is still
    stepping when the interrupt comes, whatever the machine's speed; it is resumed to t = 10.
    The first checkpoint is written after the run takes Ctrl-C, so the interrupt comes as soon as
    its file appears."""
    import signal
    import time

    straight, cut = tmp_path / "straight", tmp_path / "cut"
    args = ["hit64", "--set", "fluid.n=32", "--set", "output.checkpoint_interval=100", "--quiet"]
    cmd = [mpiexec_or_skip(), "-n", "2", sys.executable, "-m", "turbagg", "run", *args, "--set", "time.t_end=1000",
           "--out", str(cut)]
    proc = subprocess.Popen(cmd, env=run_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (cut / "checkpoint.h5").exists() and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert err.count("interrupt: finishing the current step") == 1, err
    summary = json.loads((cut / "summary.json").read_text())
    assert summary["interrupted"] and 0 < summary["steps"] < 1000, summary["steps"]
    turbagg(2, "run", "--resume", cut, "--set", "time.t_end=10")
    turbagg(2, "run", *args, "--set", "time.t_end=10", "--out", straight)
    for key, value in state(straight).items():
        np.testing.assert_array_equal(state(cut)[key], value, err_msg=key)


def test_benchmarks_on_ranks_time_the_distributed_entry_once(tmp_path):
    """``mpiexec -n 2 turbagg bench coupled`` times the mpi entry (the particles decomposed in
    the fluid's slabs: each rank holds a part of them) and reports once; the DEM benchmark on
    ranks times the particles decomposed in space beside the serial system (here for 2 steps
    of the dilute system)."""
    js = tmp_path / "bench.json"
    done = turbagg(2, "bench", "coupled", "--case", "demo", "--set", "fluid.n=16", "--set", "particles.n_per_side=6",
                   "--repeats", "1", "--json", js)
    assert done.stdout.count("coupled demo:") == 1, done.stdout
    res = json.loads(js.read_text())
    assert res["run_backend"] == "mpi" and "2 MPI ranks" in res["device"]
    for r in res["states"]["two_way"].values():
        assert sum(r["owned_per_rank"]) == res["n_particles"] == 216 and max(r["owned_per_rank"]) < 216
    dem_js = tmp_path / "dem.json"
    script = ("import json, sys; from mpi4py import MPI; from turbagg.bench.dem import bench_dem_ranks; "
              "r = bench_dem_ranks(MPI.COMM_WORLD, steps={'dilute': 2}, repeats=1, systems=('dilute',)); "
              "MPI.COMM_WORLD.Get_rank() or open(sys.argv[1], 'w').write(json.dumps(r))")
    cmd = [mpiexec_or_skip(), "-n", "2", sys.executable, "-c", script, str(dem_js)]
    done = subprocess.run(cmd, env=run_env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    r = json.loads(dem_js.read_text())["systems"]["dilute"]
    # the lattice's planes lie farther than the halo from the slab edges: no ghosts at the start
    assert sum(r["owned_per_rank"]) == r["n"] == 36**3 and len(r["ghosts_per_rank"]) == 2
    assert r["step_s"] > 0 and r["serial_step_s"] > 0
