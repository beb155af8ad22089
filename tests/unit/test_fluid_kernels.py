"""Every numba kernel agrees with its NumPy reference (same expressions) for both dtypes."""
import numpy as np
import pytest

from turbagg.fluid import kernels, reference
from turbagg.fluid.grid import Grid
from turbagg.fluid.records import Modes, StepFactors

RTOL = {"float64": 1e-14, "float32": 1e-5}


def _setup(n, dtype, dealias="2/3", nu=0.02, dt=0.01):
    g = Grid(n, dtype, dealias)
    rt = g.real_dtype.type
    ex, ey, ez = (np.exp(-nu * dt * k.astype(np.float64) ** 2).astype(g.real_dtype)
                  for k in (g.kx, g.ky, g.kz))
    return g, Modes(g.kx, g.ky, g.kz, g.keep_x, g.keep_y, int(g.keep_z.sum())), (ex, ey, ez), rt


def _cplx(rng, shape, dtype):
    return (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)).astype(dtype)


def _close(a, b, dtype):
    scale = max(np.abs(b).max(), 1e-30)
    np.testing.assert_allclose(a, b, rtol=0, atol=RTOL[dtype] * scale)


@pytest.mark.parametrize("dealias", ["2/3", "none"])
@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_build_inverse_inputs(dtype, dealias):
    g, k, _, _ = _setup(16, dtype, dealias)
    rng = np.random.default_rng(0)
    u = _cplx(rng, (3,) + g.spectral_shape, g.complex_dtype)
    iu = g.complex_dtype.type(1j)
    m = g.dealias_mask()
    for nz_end in (k.nz_keep, g.spectral_shape[2]):
        out_nb = _cplx(rng, (6,) + g.spectral_shape, g.complex_dtype)  # garbage to overwrite
        out_np = out_nb.copy()
        before = out_nb.copy()
        kernels.build_inverse_inputs(u, k, nz_end, iu, out_nb)
        reference.build_inverse_inputs(u, k, nz_end, iu, out_np)
        _close(out_nb, out_np, dtype)
        assert np.all(out_nb[:, :, :, :nz_end][:, ~m[:, :, :nz_end]] == 0)
        np.testing.assert_array_equal(out_nb[..., nz_end:], before[..., nz_end:])


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_cross_product(dtype):
    rng = np.random.default_rng(1)
    uw = rng.standard_normal((6, 12, 10, 8)).astype(dtype)
    a, b = np.empty((3, 12, 10, 8), dtype), np.empty((3, 12, 10, 8), dtype)
    kernels.cross_product(uw, a)
    reference.cross_product(uw, b)
    _close(a, b, dtype)
    np.testing.assert_allclose(a, np.cross(uw[:3], uw[3:], axis=0), rtol=0,
                               atol=RTOL[dtype] * 10)


@pytest.mark.parametrize("has_fp", [False, True])
@pytest.mark.parametrize("first", [True, False])
@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_spectral_update(dtype, first, has_fp):
    g, k, (ex, ey, ez), rt = _setup(16, dtype)
    rng = np.random.default_rng(2)
    shape = (3,) + g.spectral_shape
    u0 = _cplx(rng, shape, g.complex_dtype)
    f_raw = _cplx(rng, shape, g.complex_dtype) * 100
    prev0 = _cplx(rng, shape, g.complex_dtype)
    fp = _cplx(rng, shape, g.complex_dtype)
    args = (k, StepFactors(ex, ey, ez, rt(1 / 16 ** 3), rt(0.01), rt(0.015), rt(0.005)), rt(0.37), 25.0)
    u_nb, p_nb = u0.copy(), prev0.copy()
    u_np, p_np = u0.copy(), prev0.copy()
    kernels.spectral_update(u_nb, f_raw.copy(), p_nb, fp, has_fp, first, *args)
    reference.spectral_update(u_np, f_raw.copy(), p_np, fp, has_fp, first, *args)
    _close(u_nb, u_np, dtype)
    _close(p_nb, p_np, dtype)
    m = g.dealias_mask()
    np.testing.assert_array_equal(p_nb[:, ~m], prev0[:, ~m])  # discarded history untouched
    kvec = np.stack(np.broadcast_arrays(*g.k_vectors()))
    div = np.abs((kvec * p_nb).sum(axis=0))[m]
    assert div.max() <= RTOL[dtype] * 10 * np.abs(p_nb).max() * 16
    assert np.all(p_nb[:, 0, 0, 0] == 0)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_low_mode_energy(dtype):
    g, k, _, _ = _setup(16, dtype)
    rng = np.random.default_rng(3)
    u = _cplx(rng, (3,) + g.spectral_shape, g.complex_dtype)
    for kf2 in (1.0, 2.0, 25.0, 30.5):
        a = kernels.low_mode_energy(u, k, g.weight_z, kf2)
        b = reference.low_mode_energy(u, k, g.weight_z, kf2)
        assert abs(a - b) <= 1e-13 * max(b, 1e-300)
    assert kernels.low_mode_energy(u, k, g.weight_z, 1.0) == 0.0


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_max_abs_sum(dtype):
    u = np.random.default_rng(4).standard_normal((3, 8, 9, 10)).astype(dtype)
    assert kernels.max_abs_sum(u) == pytest.approx(reference.max_abs_sum(u), rel=1e-15)
