"""The cuda backend's fluid: every CUDA kernel against its CPU namesake, and whole fluid runs
against the CPU backend, including checkpoints handed from one backend to the other.

In numba's CUDA simulator (the default of the test suite, tests/conftest.py) the kernels run
the CPU's arithmetic on NumPy arrays, so in float64 they must give the same bits (float32
complex scalars round differently in NumPy, by one unit in the last place); on a device
(``NUMBA_ENABLE_CUDASIM=0``, benchmarks/gpu/check.sh) they agree to a few units of round-off
(fused multiply-adds). The FFTs differ between the backends (pyFFTW against numpy.fft or
cuFFT), so whole runs agree to round-off growth, measured against the state's size.
"""
import numpy as np
import pytest

from test_fluid_kernels import _cplx, _setup
from turbagg.fluid import kernels
from turbagg.fluid.records import Modes, StepFactors

N = 8  # the simulator runs one Python thread per CUDA thread: keep grids tiny
#: Round-off of one kernel call on a device, relative to the largest entry.
DEVICE_RTOL = {"float64": 1e-14, "float32": 1e-6}


def _on(backend, md: Modes) -> Modes:
    d = backend.to_device
    return Modes(d(md.kx), d(md.ky), d(md.kz), d(md.keep_x), d(md.keep_y), md.nz_keep)


def _same(a, b, dtype, on_simulator):
    # float32 complex arithmetic rounds differently in NumPy's scalars (the simulator) and in
    # numba's compiled code, by one unit in the last place; float64 is the same bits
    if on_simulator and dtype == "float64":
        np.testing.assert_array_equal(a, b)
    else:
        np.testing.assert_allclose(a, b, rtol=0, atol=DEVICE_RTOL[dtype] * max(np.abs(b).max(), 1e-30))


@pytest.mark.parametrize("dealias", ["2/3", "none"])
@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_inverse_inputs_and_lamb_vector(cuda_backend, on_simulator, dtype, dealias):
    g, md, _, _ = _setup(N, dtype, dealias)
    ck, dev, host = cuda_backend.fluid, cuda_backend.to_device, cuda_backend.to_host
    rng = np.random.default_rng(0)
    u = _cplx(rng, (3,) + g.spectral_shape, g.complex_dtype)
    iu = g.complex_dtype.type(1j)
    for nz_end in (md.nz_keep, g.spectral_shape[2]):
        garbage = _cplx(rng, (6,) + g.spectral_shape, g.complex_dtype)
        out_cpu, out_gpu = garbage.copy(), dev(garbage.copy())
        kernels.build_inverse_inputs(u, md, nz_end, iu, out_cpu)
        ck.build_inverse_inputs(dev(u), _on(cuda_backend, md), nz_end, iu, out_gpu)
        _same(host(out_gpu), out_cpu, dtype, on_simulator)
    uw = rng.standard_normal((6,) + g.real_shape).astype(g.real_dtype)
    lamb_cpu = np.empty((3,) + g.real_shape, g.real_dtype)
    lamb_gpu = dev(np.empty_like(lamb_cpu))
    kernels.cross_product(uw, lamb_cpu)
    ck.cross_product(dev(uw), lamb_gpu)
    _same(host(lamb_gpu), lamb_cpu, dtype, on_simulator)


@pytest.mark.parametrize("first,has_fp", [(True, False), (False, True)])
@pytest.mark.parametrize("dealias", ["2/3", "none"])
@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_spectral_update(cuda_backend, on_simulator, dtype, dealias, first, has_fp):
    g, md, (ex, ey, ez), rt = _setup(N, dtype, dealias)
    dev, host = cuda_backend.to_device, cuda_backend.to_host
    rng = np.random.default_rng(2)
    shape = (3,) + g.spectral_shape
    u0, f_raw, prev0, fp = (_cplx(rng, shape, g.complex_dtype) for _ in range(4))
    fac = StepFactors(ex, ey, ez, rt(1 / N ** 3), rt(0.01), rt(0.015), rt(0.005))
    fac_dev = StepFactors(dev(ex), dev(ey), dev(ez), *fac[3:])
    u_cpu, p_cpu = u0.copy(), prev0.copy()
    kernels.spectral_update(u_cpu, f_raw, p_cpu, fp, has_fp, first, md, fac, rt(0.37), 6.0)
    u_gpu, p_gpu = dev(u0.copy()), dev(prev0.copy())
    cuda_backend.fluid.spectral_update(u_gpu, dev(f_raw), p_gpu, dev(fp), has_fp, first, _on(cuda_backend, md),
                                       fac_dev, rt(0.37), 6.0)
    _same(host(u_gpu), u_cpu, dtype, on_simulator)
    _same(host(p_gpu), p_cpu, dtype, on_simulator)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_reductions(cuda_backend, dtype):
    g, md, _, _ = _setup(N, dtype)
    dev = cuda_backend.to_device
    rng = np.random.default_rng(3)
    u = _cplx(rng, (3,) + g.spectral_shape, g.complex_dtype)
    for kf2 in (1.0, 2.0, 6.0, 30.5):  # empty band, |k| = 1 only, two shells, every retained mode
        a = cuda_backend.fluid.low_mode_energy(dev(u), _on(cuda_backend, md), dev(g.weight_z), kf2)
        b = kernels.low_mode_energy(u, md, g.weight_z, kf2)
        assert abs(a - b) <= 1e-14 * b  # grouped by row against one accumulator: round-off
    assert cuda_backend.fluid.low_mode_energy(dev(u), _on(cuda_backend, md), dev(g.weight_z), 1.0) == 0.0
    r = rng.standard_normal((3, N, N + 1, N + 2)).astype(dtype)
    assert cuda_backend.fluid.max_abs_sum(dev(r)) == kernels.max_abs_sum(r)  # a maximum is exact


def _solver(backend, power, fft="auto", dtype="float64"):
    from turbagg.fluid.solver import FluidSolver

    return FluidSolver(N, 0.02, 0.01, dtype=dtype, forcing_power=power, k_f=2.5, fft=fft, threads=1,
                       backend=backend)


@pytest.mark.parametrize("power", [0.0, 0.05])
def test_fluid_steps_agree_with_the_cpu(cuda_backend, on_simulator, power):
    """Unforced, the stand-in (numpy.fft, the CPU's arithmetic) steps to the same bits as the
    CPU backend on numpy.fft; forced, the forcing coefficient's sum is grouped differently
    (round-off). Diagnostics, the CFL number and the spectrum come back to the host."""
    from turbagg.fluid import initial

    cpu, gpu = _solver(None, power, fft="numpy"), _solver(cuda_backend, power)
    u0 = initial.random_field(cpu.grid, seed=4, energy=0.5, k_peak=2.0)
    a, b = cpu.make_state(u0), gpu.make_state(u0)
    fp = 1e-3 * _cplx(np.random.default_rng(5), a.u_hat.shape, a.u_hat.dtype)
    for i in range(4):
        cpu.step(a, fp if i == 2 else None)
        gpu.step(b, cuda_backend.to_device(fp) if i == 2 else None)
        gpu.check_finite(b)
    got = gpu.host_arrays(b)
    if on_simulator and power == 0.0:
        np.testing.assert_array_equal(got["u_hat"], a.u_hat)
        np.testing.assert_array_equal(got["rhs_prev"], a.rhs_prev)
    else:
        np.testing.assert_allclose(got["u_hat"], a.u_hat, rtol=0, atol=1e-13 * np.abs(a.u_hat).max())
    da, db = cpu.diagnostics(a), gpu.diagnostics(b)
    for key in ("q", "epsilon", "forcing_c", "power_in"):
        assert db[key] == pytest.approx(da[key], rel=1e-12, abs=1e-300)
    assert gpu.cfl(b) == pytest.approx(cpu.cfl(a), rel=1e-12)
    (k_cpu, e_cpu), (k_gpu, e_gpu) = cpu.spectrum(a), gpu.spectrum(b)
    np.testing.assert_array_equal(k_gpu, k_cpu)
    assert isinstance(e_gpu, np.ndarray) and e_gpu.sum() == pytest.approx(db["q"], rel=1e-12)
    np.testing.assert_allclose(e_gpu, e_cpu, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(gpu.velocity(b), cpu.velocity(a), rtol=0, atol=1e-13)


def test_a_blow_up_is_caught_on_the_device(cuda_backend):
    from turbagg.fluid.solver import FluidInstabilityError

    gpu = _solver(cuda_backend, 0.0)
    state = gpu.make_state(np.zeros((3,) + gpu.grid.spectral_shape, complex))
    state.u_hat[1, 1, 0, 0] = np.nan
    with pytest.raises(FluidInstabilityError, match="u_hat has NaN"):
        gpu.check_finite(state)


TINY = ["fluid.n=8", "fluid.dt=0.02", "time.t_end=0.2", "output.interval=0.1", "output.checkpoint_interval=0.1",
        "output.spectrum_interval=0.1", "output.field_interval=0.2", "output.progress=false"]


def _final(run_dir):
    from turbagg.io.checkpoint import read_checkpoint

    arrays, attrs = read_checkpoint(run_dir / "checkpoint.h5")
    return arrays["fluid/u_hat"], int(attrs["step"])


@pytest.mark.parametrize("first,then", [("cpu", "cuda"), ("cuda", "cpu")])
def test_checkpoints_move_between_backends(cuda_backend, monkeypatch, tmp_path, first, then):
    """A run checkpointed halfway on one backend and resumed on the other ends where the run
    on the CPU alone ends, to round-off (the FFT libraries differ)."""
    import turbagg.backends as backends
    from turbagg import Simulation

    monkeypatch.setitem(backends._LOADED, "cuda", cuda_backend)
    whole = Simulation.from_case("tgv", set=dict(s.split("=") for s in TINY), out=tmp_path / "whole")
    whole.run()
    half = dict(s.split("=") for s in TINY) | {"time.t_end": "0.1", "run.backend": first}
    Simulation.from_case("tgv", set=half, out=tmp_path / "moved").run()
    Simulation.resume(tmp_path / "moved", [("time.t_end", 0.2), ("run.backend", then)]).run()
    (u_whole, n_whole), (u_moved, n_moved) = _final(tmp_path / "whole"), _final(tmp_path / "moved")
    assert n_moved == n_whole == 10
    np.testing.assert_allclose(u_moved, u_whole, rtol=0, atol=1e-13 * np.abs(u_whole).max())
    assert np.abs(u_whole).max() > 0.1  # a live flow, not a decayed one


PTX_CHECK = r"""
import numba
import numpy as np
from numba import cuda

from turbagg.backends import cuda_fluid
from turbagg.fluid.solver import FluidSolver

for dtype in ("float64", "float32"):
    s = FluidSolver(8, 0.02, 0.01, dtype=dtype, forcing_power=0.1, threads=1)
    u = s._fhat
    args = {"build_inverse_inputs": (u, s._modes, s._nz_end, s._iu, s._spec),
            "cross_product": (s._phys, s._lamb),
            "spectral_update": (u, s._fhat, u, u, True, False, s._modes, s._factors, s.grid.real_dtype.type(0.1),
                                s._kf2),
            "low_mode_energy": (u, s._modes, s._weight_z, s._kf2, np.zeros(8)),
            "max_abs_sum": (s._lamb, np.zeros(64))}
    for name, kernel in cuda_fluid.KERNELS.items():
        cuda.compile_ptx(kernel, tuple(numba.typeof(a) for a in args[name]), cc=(9, 0))
print("compiled", len(cuda_fluid.KERNELS), "kernels x 2 dtypes")
"""


def test_kernels_compile_for_a_device():
    """The simulator runs the kernels as Python; this types and compiles each one, with the
    argument types the solver passes, to PTX for compute capability 9.0 (H100), which needs
    numba-cuda's NVVM and NVRTC but no GPU."""
    from conftest import compile_for_device

    assert "compiled 5 kernels x 2 dtypes" in compile_for_device(PTX_CHECK)
