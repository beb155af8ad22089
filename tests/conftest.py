"""Shared fixtures: tiny run configs that exercise the whole run machinery in seconds."""
import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# CUDA kernels run in numba's CUDA simulator unless the caller asks for the device
# (NUMBA_ENABLE_CUDASIM=0, as benchmarks/gpu/check.sh does); set before numba is imported.
os.environ.setdefault("NUMBA_ENABLE_CUDASIM", "1")

TINY_FORCED = """
description = "tiny forced run for tests"
[fluid]
n = 16
nu = 0.02
dt = 0.01
init = "random"
seed = 7
init_energy = 0.1
init_k_peak = 2.0
[forcing]
power = 0.01
k_f = 2.5
[time]
t_end = 0.2
[output]
interval = 0.05
spectrum_interval = 0.1
checkpoint_interval = 0.1
progress = false
"""


TINY_DEM = """
description = "tiny adhesive gas"
[fluid]
dt = 0.01
[particles]
layout = "lattice"
n_per_side = 5
radius = 0.3
density = 10.0
velocity_std = 1.5
seed = 3
[contact]
surface_energy = 0.2
[coupling]
mode = "none"
[time]
t_end = 0.4
particle_substeps = 5
collision_substeps = 10
[output]
interval = 0.05
snapshot_interval = 0.2
checkpoint_interval = 0.1
progress = false
"""


@pytest.fixture
def tiny_case(tmp_path):
    """Path of a 16³ forced-turbulence config (20 steps)."""
    p = tmp_path / "tiny.toml"
    p.write_text(TINY_FORCED)
    return p


@pytest.fixture
def dem_case(tmp_path):
    """Path of a 5³-particle adhesive gas without fluid (40 fluid-step equivalents)."""
    p = tmp_path / "dem.toml"
    p.write_text(TINY_DEM)
    return p


def load_example(name: str):
    """The script ``examples/<name>.py`` as a module (the examples are scripts, not a package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def cuda_backend():
    """The cuda backend: on NumPy arrays and numpy.fft standing in for CuPy in numba's CUDA
    simulator, on CuPy and the device otherwise."""
    import numpy as np
    from numba import config

    from turbagg.backends import Backend, get_backend
    from turbagg.backends.cuda import CudaEntry

    if config.ENABLE_CUDASIM:
        return Backend("cuda", CudaEntry(np, np.fft))
    return get_backend("cuda")


@pytest.fixture(scope="session")
def on_simulator():
    """True where the CUDA kernels run in the simulator (the same arithmetic as the CPU,
    so the same bits); False on a device (round-off, see turbagg.backends.cuda_fluid)."""
    from numba import config

    return bool(config.ENABLE_CUDASIM)


#: Prepended to a PTX check: device functions that a kernel calls are compiled for the current
#: device's compute capability, and there is no device here, so name the H100's (9.0).
PTX_PRELUDE = """
from types import SimpleNamespace
from numba.cuda import dispatcher
dispatcher.get_current_device = lambda: SimpleNamespace(compute_capability=(9, 0))
"""


def compile_for_device(script: str) -> str:
    """Run ``script`` (it calls ``numba.cuda.compile_ptx`` on kernels, cc=(9, 0)) in a process
    without the CUDA simulator; fails the test on an error, returns its output. Compiling to PTX
    types and lowers a kernel for the real target, which needs numba-cuda's NVVM and NVRTC but
    no GPU, and catches what the simulator (which runs kernels as Python) would not."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="0")
    done = subprocess.run([sys.executable, "-c", PTX_PRELUDE + script], env=env, capture_output=True, text=True,
                          timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout
