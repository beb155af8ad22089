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

    other = Backend("cpu-copy", SimpleNamespace(**{name: getattr(cpu, name) for name in cpu.__all__}))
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


def test_a_backend_runs_only_the_parts_it_has():
    """A run that needs a part its backend lacks is refused before it starts; one that needs
    only the parts it has goes (an entry with the CPU's functions and two of its parts)."""
    from types import SimpleNamespace

    from turbagg.backends import Backend, cpu
    from turbagg.run.compose import compose

    entry = SimpleNamespace(**{name: getattr(cpu, name) for name in cpu.__all__} | {"PARTS": ("fluid", "particles")})
    partial = Backend("partial", entry)
    with pytest.raises(BackendError, match="'partial' has no coupling kernels yet .it runs fluid, particles"):
        compose(load_config("demo"), backend=partial)
    compose(load_config("dem-gas"), backend=partial)  # a run without fluid goes


def test_asking_for_a_missing_gpu_stack_is_a_clear_error(tmp_path, capsys):
    """Without CuPy (CI, this machine) ``run.backend = "cuda"`` exits with status 2, names what
    to install and writes nothing; a CPU FFT library named with it is a config error."""
    import importlib.util

    from turbagg.cli import main
    from turbagg.config import ConfigError

    if importlib.util.find_spec("cupy") is not None:
        pytest.skip("CuPy is installed here: the cuda backend may run")
    assert main(["run", "tgv", "--out", str(tmp_path / "r"), "--set", "run.backend=cuda"]) == 2
    err = capsys.readouterr().err
    assert "backend 'cuda' cannot run here" in err and "pip install -e '.[cuda]'" in err
    assert not (tmp_path / "r").exists()
    with pytest.raises(ConfigError, match='fluid.fft = "pyfftw" is a CPU FFT library'):
        load_config("tgv", ["run.backend=cuda", "fluid.fft=pyfftw"])
    with pytest.raises(ConfigError, match="run.backend"):
        load_config("tgv", ["run.backend=opencl"])



@pytest.mark.parametrize("launcher", ["PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE"])
def test_a_run_on_mpi_ranks_takes_the_distributed_entry(monkeypatch, launcher):
    """Started by mpiexec on R > 1 ranks (the launcher's variable), run.backend = "cpu" means the
    distributed entry; one GPU cannot span ranks; without mpiexec nothing changes."""
    from turbagg.run.compose import backend_name

    for name in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE"):
        monkeypatch.delenv(name, raising=False)
    assert (backend_name("cpu"), backend_name("cuda")) == ("cpu", "cuda")
    monkeypatch.setenv(launcher, "1")
    assert backend_name("cpu") == "cpu"
    monkeypatch.setenv(launcher, "2")
    assert (backend_name("cpu"), backend_name("mpi")) == ("mpi", "mpi")
    with pytest.raises(BackendError, match='run.backend = "cuda" runs in one process, but this run was started '
                                           'on 2 MPI ranks'):
        backend_name("cuda")


def test_asking_for_a_missing_mpi_stack_is_a_clear_error(monkeypatch, tmp_path, capsys):
    """Without mpi4py-fft a run on ranks exits with status 2 and names what to install: R serial
    copies of the run never start."""
    import sys

    from turbagg import backends
    from turbagg.cli import main

    for module in ("mpi4py", "mpi4py.MPI", "mpi4py_fft"):  # imports fail as if not installed
        monkeypatch.setitem(sys.modules, module, None)
    monkeypatch.delitem(backends._LOADED, "mpi", raising=False)
    monkeypatch.setenv("PMI_SIZE", "2")
    assert main(["run", "tgv", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "backend 'mpi' cannot run here" in err and "pip install -e '.[mpi]'" in err
    assert not (tmp_path / "r").exists()


def test_the_serial_layout_holds_the_whole_grid():
    """The layout of the serial FFTs: the whole grid, and sums, gathers and blocks that return
    their argument itself (the serial solver's numbers cannot change through them)."""
    from turbagg.fluid.fft import make_backend

    layout = make_backend("numpy", 16).layout
    assert (layout.ranks, layout.real_shape, layout.spectral_shape) == (1, (16, 16, 16), (16, 16, 9))
    a = np.ones((3, 16, 16, 9))
    assert layout.local(a) is a and layout.gather(a) is a and layout.sum(a) is a and layout.max(2.5) == 2.5
    assert layout.owns_origin()
