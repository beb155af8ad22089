"""FFT backends: normalisation, agreement between backends, errors for missing/unknown ones."""
import sys

import numpy as np
import pytest

from turbagg.fluid.fft import BACKEND_NAMES, make_backend

TOL = {"float64": 1e-13, "float32": 2e-5}


def _field(n, dtype, seed=0):
    return np.random.default_rng(seed).standard_normal((n, n, n)).astype(dtype)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("name", BACKEND_NAMES)
def test_normalisation_and_roundtrip(name, dtype):
    n = 16
    b = make_backend(name, n, dtype, threads=2)
    x = _field(n, dtype)
    xh = b.forward(x)
    assert xh.shape == (n, n, n // 2 + 1) and xh.dtype == b.complex_dtype
    ref = np.fft.rfftn(x.astype(np.float64)) / n ** 3
    np.testing.assert_allclose(xh, ref, atol=TOL[dtype] * np.abs(ref).max())
    assert abs(xh[0, 0, 0] - x.astype(np.float64).mean()) < TOL[dtype]
    y = b.backward(xh)
    assert y.dtype == x.dtype
    np.testing.assert_allclose(y, x, atol=10 * TOL[dtype] * np.abs(x).max())


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_backends_agree_on_raw_plans(dtype):
    n = 16
    x = _field(n, dtype, seed=1)
    outs_f, outs_b = [], []
    for name in BACKEND_NAMES:
        b = make_backend(name, n, dtype, threads=2)
        xin, xo = b.empty_real(), b.empty_spectral()
        run = b.plan_forward(xin, xo)
        xin[...] = x
        run()
        outs_f.append(xo.copy())
        hin, ho = b.empty_spectral(), b.empty_real()
        runb = b.plan_backward(hin, ho)
        hin[...] = outs_f[0] / n ** 3
        runb()
        outs_b.append(ho.copy())
    for a in outs_f[1:]:
        np.testing.assert_allclose(a, outs_f[0], atol=TOL[dtype] * np.abs(outs_f[0]).max())
    for a in outs_b:
        np.testing.assert_allclose(a, x, atol=10 * TOL[dtype] * np.abs(x).max())


def test_auto_is_pyfftw():
    assert make_backend("auto", 8).name == "pyfftw"


def test_threads_default_to_all_cores():
    import os
    assert make_backend("scipy", 8).threads == os.cpu_count()


def test_missing_backend_raises(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyfftw", None)  # import of pyfftw now fails
    with pytest.raises(ImportError, match="'pyfftw' was requested"):
        make_backend("pyfftw", 8)
    with pytest.raises(ImportError, match="'pyfftw' was requested"):
        make_backend("auto", 8)


def test_unknown_backend_and_stray_wisdom_raise():
    with pytest.raises(ValueError, match="unknown FFT backend"):
        make_backend("fftpack", 8)
    with pytest.raises(ValueError, match="no planner"):
        make_backend("numpy", 8, wisdom=(b"", b"", b""))


def test_wrong_buffer_shape_raises():
    b = make_backend("numpy", 8)
    with pytest.raises(ValueError, match="shape"):
        b.plan_forward(np.zeros((8, 8, 9)), b.empty_spectral())


def test_wisdom_export_roundtrip():
    b = make_backend("pyfftw", 8, threads=1)
    b.plan_forward(b.empty_real(), b.empty_spectral())
    w = b.export_wisdom()
    assert isinstance(w, tuple) and len(w) == 3 and all(isinstance(p, bytes) for p in w)
    b2 = make_backend("pyfftw", 8, threads=1, wisdom=w)
    assert b2.name == "pyfftw"


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("n", [8, 18, 32])
@pytest.mark.parametrize("name", BACKEND_NAMES)
def test_truncated_transforms_match_full(name, n, dtype):
    from turbagg.fluid.grid import Grid

    g = Grid(n, dtype)
    k_max = g.k_keep_max
    m = g.dealias_mask()
    b = make_backend(name, n, dtype, threads=2)
    rng = np.random.default_rng(n)
    x_hat = (np.fft.rfftn(rng.standard_normal((n, n, n))) / n ** 3 * m).astype(b.complex_dtype)
    xin, xout = b.empty_spectral(), b.empty_real()
    run = b.plan_backward_truncated(xin, xout, k_max)
    xin[...] = x_hat
    run()
    ref = np.fft.irfftn(x_hat.astype(np.complex128) * n ** 3, s=(n,) * 3, axes=(0, 1, 2))
    np.testing.assert_allclose(xout, ref, atol=10 * TOL[dtype] * np.abs(ref).max())
    # forward: valid inside the kept cube only
    x = _field(n, dtype, seed=3)
    fin, fout = b.empty_real(), b.empty_spectral()
    runf = b.plan_forward_truncated(fin, fout, k_max)
    fin[...] = x
    runf()
    reff = np.fft.rfftn(x.astype(np.float64))
    np.testing.assert_allclose(fout[m], reff[m], atol=TOL[dtype] * np.abs(reff).max())
    with pytest.raises(ValueError, match="k_max"):
        b.plan_forward_truncated(fin, fout, n // 2)
