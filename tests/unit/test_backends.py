"""The backend table: one object per name, a clear error for a missing one, the physics
modules take their kernels from it, and a run sets the kernels' threads once."""
import numba
import numpy as np
import pytest

from turbagg.backends import BACKENDS, BackendError, get_backend
from turbagg.config import load_config


def test_table_and_errors():
    assert "cpu" in BACKENDS
    assert get_backend("cpu") is get_backend()
    with pytest.raises(BackendError, match="unknown backend 'opencl'; choose one of cpu"):
        get_backend("opencl")


def test_cpu_entry_lowers_to_the_cpu_modules():
    from turbagg.coupling import interpolation
    from turbagg.fluid import kernels
    from turbagg.particles import integrator

    b = get_backend("cpu")
    assert b.xp is np and b.fluid is kernels
    assert b.coupling.interpolate is interpolation.interpolate
    assert b.particles.advance is integrator.advance


def test_fluid_and_particles_must_share_a_backend():
    from types import SimpleNamespace

    from turbagg.backends import Backend, cpu
    from turbagg.coupling.settings import CouplingSettings
    from turbagg.coupling.stepper import CoupledStepper
    from turbagg.fluid.solver import FluidSolver
    from turbagg.particles.initial import lattice
    from turbagg.particles.material import Material
    from turbagg.particles.system import DEMSystem

    other = Backend("cpu-copy", SimpleNamespace(set_threads=cpu.set_threads, xp=cpu.xp, fluid=cpu.fluid,
                                                make_fft=cpu.make_fft, coupling=cpu.coupling,
                                                particles=cpu.particles))
    solver = FluidSolver(16, 0.01, 0.005, threads=1, backend=other)
    dem = DEMSystem(lattice(2, 2 * np.pi, 0.05, 10.0), Material(young_modulus=1e6, surface_energy=0.2))
    with pytest.raises(ValueError, match="same one"):
        CoupledStepper(solver, dem, CouplingSettings(mode="one-way"))


def test_a_run_sets_the_kernel_threads_once(tmp_path):
    from turbagg.run.compose import compose

    before = numba.get_num_threads()
    try:
        compose(load_config("tgv", ["fluid.n=16", "fluid.threads=1"]))
        assert numba.get_num_threads() == 1
    finally:
        numba.set_num_threads(before)
