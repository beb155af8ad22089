"""Initial fields: analytic fields match their formulas, random field spectrum/energy/seeding,
HDF5 input (spectral, physical, resampling, errors)."""
import h5py
import numpy as np
import pytest

from turbagg.fluid import initial
from turbagg.fluid.diagnostics import kinetic_energy, shell_spectrum
from turbagg.fluid.grid import Grid


def _phys(g, u_hat):
    n = g.n
    return np.fft.irfftn(u_hat.astype(np.complex128) * n ** 3, s=(n,) * 3, axes=(1, 2, 3))


def _div(g, u_hat):
    kx, ky, kz = g.k_vectors()
    return np.abs(kx * u_hat[0] + ky * u_hat[1] + kz * u_hat[2]).max()


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_analytic_fields_match_formulas(dtype):
    g = Grid(16, dtype)
    X, Y, Z = g.mesh()
    tol = 1e-15 if dtype == "float64" else 1e-7
    cases = {
        "tg": (initial.taylor_green(g, amplitude=1.5),
               [1.5 * np.sin(X) * np.cos(Y) * np.cos(Z), -1.5 * np.cos(X) * np.sin(Y) * np.cos(Z),
                0 * X]),
        "tg2d": (initial.taylor_green_2d(g),
                 [np.sin(X) * np.cos(Y) + 0 * Z, -np.cos(X) * np.sin(Y) + 0 * Z, 0 * (X + Y + Z)]),
        "abc": (initial.abc(g, k=2, A=1.0, B=0.5, C=0.3),
                [np.sin(2 * Z) + 0.3 * np.cos(2 * Y) + 0 * X,
                 0.5 * np.sin(2 * X) + np.cos(2 * Z) + 0 * Y,
                 0.3 * np.sin(2 * Y) + 0.5 * np.cos(2 * X) + 0 * Z]),
    }
    for name, (u_hat, formula) in cases.items():
        assert u_hat.dtype == g.complex_dtype and u_hat.shape == (3,) + g.spectral_shape
        u = _phys(g, u_hat)
        for c in range(3):
            np.testing.assert_allclose(u[c], np.broadcast_to(formula[c], u[c].shape), atol=10 * tol,
                                       err_msg=name)
        assert _div(g, u_hat) <= tol


def test_taylor_green_energy_and_dissipation():
    g = Grid(16)
    u = initial.taylor_green(g, amplitude=2.0)
    assert kinetic_energy(g, u) == pytest.approx(4.0 / 8, rel=1e-15)


def test_abc_is_beltrami():
    g = Grid(16)
    k = 3
    u = initial.abc(g, k=k, A=0.3, B=1.0, C=0.8)
    kx, ky, kz = g.k_vectors()
    w = np.stack([1j * (ky * u[2] - kz * u[1]), 1j * (kz * u[0] - kx * u[2]),
                  1j * (kx * u[1] - ky * u[0])])
    np.testing.assert_allclose(w, k * u, atol=1e-15)


def test_random_field_properties():
    g = Grid(32)
    u = initial.random_field(g, seed=11, energy=0.7, k_peak=4.0)
    assert u.dtype == np.complex128
    assert kinetic_energy(g, u) == pytest.approx(0.7, rel=1e-13)
    assert np.all(u[:, 0, 0, 0] == 0)
    assert _div(g, u) < 1e-15
    assert np.all(u[:, ~g.dealias_mask()] == 0)
    np.testing.assert_allclose(_phys(g, u).mean(axis=(1, 2, 3)), 0, atol=1e-16)
    np.testing.assert_array_equal(u, initial.random_field(g, seed=11, energy=0.7, k_peak=4.0))
    assert not np.array_equal(u, initial.random_field(g, seed=12, energy=0.7, k_peak=4.0))
    # shell spectrum follows k^4 exp(-2 (k/kp)^2) up to sampling noise; the peak is at kp
    k, e = shell_spectrum(g, u)
    model = initial.model_spectrum(k, 4.0)
    model *= 0.7 / model[1:11].sum()
    sel = slice(2, 9)
    ratio = e[sel] / model[sel]
    assert np.all(np.abs(ratio - 1) < 0.35)
    assert 3 <= int(np.argmax(e)) <= 5


def test_random_field_float32():
    g = Grid(16, "float32")
    u = initial.random_field(g, seed=1, energy=0.2, k_peak=2.0)
    assert u.dtype == np.complex64
    assert kinetic_energy(g, u) == pytest.approx(0.2, rel=1e-6)


def test_from_hdf5_spectral_physical_and_resampled(tmp_path):
    g = Grid(16)
    u_hat = initial.random_field(g, seed=2, energy=0.3, k_peak=2.0)
    p = tmp_path / "spec.h5"
    with h5py.File(p, "w") as f:
        f["fluid/u_hat"] = u_hat
    np.testing.assert_array_equal(initial.from_hdf5(p, g), u_hat)
    # zero-padding to 24^3 then truncating back is lossless for a band-limited field
    g24 = Grid(24)
    up = initial.from_hdf5(p, g24)
    assert up.shape == (3,) + g24.spectral_shape
    assert kinetic_energy(g24, up) == pytest.approx(0.3, rel=1e-14)
    np.testing.assert_array_equal(initial.resample(up, 16), u_hat)
    # physical dataset 'u'
    q = tmp_path / "phys.h5"
    with h5py.File(q, "w") as f:
        f["u"] = _phys(g, u_hat)
    np.testing.assert_allclose(initial.from_hdf5(q, g), u_hat, atol=1e-16)
    assert initial.from_hdf5(q, Grid(16, "float32")).dtype == np.complex64


def test_from_hdf5_errors_name_file_and_dataset(tmp_path):
    p = tmp_path / "empty.h5"
    with h5py.File(p, "w") as f:
        f["other"] = np.zeros(3)
    with pytest.raises(ValueError, match=r"empty\.h5.*'fluid/u_hat'.*'u'"):
        initial.from_hdf5(p, Grid(16))
    q = tmp_path / "bad.h5"
    with h5py.File(q, "w") as f:
        f["u"] = np.zeros((3, 16, 16, 8))
    with pytest.raises(ValueError, match=r"bad\.h5.*shape"):
        initial.from_hdf5(q, Grid(16))
