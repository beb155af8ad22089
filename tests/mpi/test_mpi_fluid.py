"""The fluid on 2 MPI ranks against the serial fluid (issue: distributed runs with MPI).

Each test starts ``mpiexec -n 2`` on tests/mpi/fluid_ranks.py, steps the same 32^3 setup here
on the serial CPU backend, and compares the state after 100 steps, the energy after each step,
the spectrum, the CFL number, the mean flow and the physical velocity.

Tolerance: 1e-12 of each quantity's largest entry. The two runs do the same arithmetic except
the FFTs (FFTW plans of different shapes: the same transforms to a few ulp) and the order of the
global sums (each rank sums its block, then the ranks are added), so they differ by round-off,
which 100 steps of a smooth (TGV) or forced 32^3 flow amplify little (4e-16 seen for the
forced flow). A wrong block, a missing or doubled reduction, or a lost mode gives differences
of order one.

Without mpiexec, mpi4py or mpi4py-fft these tests skip, unless ``TURBAGG_REQUIRE_MPI=1`` (set by
.ci/run, which installs them), where they fail.
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fluid_setups import SETUPS
from turbagg.backends import get_backend

HERE = Path(__file__).parent
STEPS = 100
RTOL = 1e-12


def mpiexec_or_skip() -> str:
    """The mpiexec next to this Python (the MPI wheels put it there) or on PATH."""
    missing = []
    for module in ("mpi4py", "mpi4py_fft"):
        try:
            __import__(module)
        except ImportError:
            missing.append(module)
    exe = shutil.which("mpiexec", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    if exe is None:
        missing.append("mpiexec")
    if missing:
        message = f"MPI tests need {', '.join(missing)} (pip install -e '.[mpi]')"
        if os.environ.get("TURBAGG_REQUIRE_MPI") == "1":
            pytest.fail(message)
        pytest.skip(message)
    return exe


def run_env() -> dict:
    """The environment of a process on ranks: Open MPI may run as root (CI does), and each rank
    (and each serial process compared with them) takes one thread."""
    return dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
                NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")


def run_on_ranks(ranks: int, script: str, *args, timeout=600):
    """Run ``script`` (in tests/mpi) on ``ranks`` ranks; fails with its output."""
    cmd = [mpiexec_or_skip(), "-n", str(ranks), sys.executable, str(HERE / script), *map(str, args)]
    done = subprocess.run(cmd, env=run_env(), capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{' '.join(cmd)} failed:\n{done.stdout}\n{done.stderr}"
    return done


def json_on_ranks(ranks: int, script: str, out: Path) -> dict:
    """:func:`run_on_ranks` of a script that writes JSON to the path it is given: that JSON."""
    import json

    run_on_ranks(ranks, script, out)
    return json.loads(out.read_text())


def close(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    scale = np.abs(b).max()
    assert a.shape == b.shape, what
    assert np.abs(a - b).max() <= RTOL * scale, f"{what}: {np.abs(a - b).max() / scale:.3e} of its largest entry"


@pytest.mark.parametrize("name", sorted(SETUPS))
def test_two_ranks_step_as_the_serial_fluid(name, tmp_path):
    out = tmp_path / f"{name}.npz"
    run_on_ranks(2, "fluid_ranks.py", name, STEPS, out)
    ranks = np.load(out)
    assert int(ranks["ranks"]) == 2

    backend = get_backend("cpu")
    solver, u_hat = SETUPS[name](backend)
    state = solver.make_state(u_hat)
    q = []
    for _ in range(STEPS):
        solver.step(state)
        q.append(solver.diagnostics(state)["q"])
    serial = solver.host_arrays(state)
    d = solver.diagnostics(state)

    close(ranks["u_hat"], serial["u_hat"], "u_hat")
    close(ranks["rhs_prev"], serial["rhs_prev"], "rhs_prev")
    close(ranks["q"], q, "q(t)")
    close(ranks["spectrum"], solver.spectrum(state)[1], "spectrum")
    close(ranks["velocity"], solver.velocity(state), "velocity")
    close(ranks["cfl"], solver.cfl(state), "CFL number")
    close(ranks["epsilon"], d["epsilon"], "epsilon")
    close(ranks["e_low"], d["e_low"], "E_low")
    # the mean flow: only the rank holding k = 0 has it, and nothing changes it (exact)
    np.testing.assert_array_equal(ranks["mean_velocity"], d["mean_velocity"])


def test_the_bench_counts_what_the_transposes_send(tmp_path):
    """``mpiexec -n 2 turbagg bench fluid``: one report from rank 0, with the bytes each rank
    sends per step read off mpi4py-fft's MPI datatypes equal to the slab model (9 transposes,
    each sending (R-1)/R of the rank's N^2 (N/2+1)/R complex values): a step that moved more,
    or a transform that was not one transpose, would differ."""
    out = tmp_path / "bench.json"
    cmd = [mpiexec_or_skip(), "-n", "2", sys.executable, "-m", "turbagg", "bench", "fluid", "--n", "32",
           "--repeats", "2", "--json", str(out)]
    done = subprocess.run(cmd, env=run_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("fluid step at N=32") == 1
    import json

    r = json.loads(out.read_text())
    assert (r["ranks"], r["run_backend"], r["threads"]) == (2, "mpi", 1)
    assert r["comm_bytes_per_step"] == r["comm_bytes_per_step_model"] == 9 * 32 * 32 * 17 * 16 // 4
