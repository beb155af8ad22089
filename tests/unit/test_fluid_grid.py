"""Grid: sizes, dealias mask (counted analytically), counting weights, Parseval."""
import numpy as np
import pytest

from turbagg.fluid.grid import Grid


@pytest.mark.parametrize("n", [7, 9, 15, 6, 4, 0, -8])
def test_bad_sizes_raise(n):
    with pytest.raises(ValueError, match="even and >= 8"):
        Grid(n)


def test_bad_dtype_and_rule_raise():
    with pytest.raises(ValueError, match="dtype"):
        Grid(16, dtype="float16")
    with pytest.raises(ValueError, match="dealias"):
        Grid(16, dealias="3/2")


@pytest.mark.parametrize("n", [8, 16, 18, 24, 32, 48, 64])
def test_two_thirds_mask_count(n):
    g = Grid(n)
    # keep |k_i| < N/3: K = ceil(N/3) - 1 = (N-1)//3 per component; full axes 2K+1, half axis K+1
    K = (n - 1) // 3
    assert 3 * K < n <= 3 * (K + 1)
    m = g.dealias_mask()
    assert m.sum() == (2 * K + 1) ** 2 * (K + 1)
    assert m[0, 0, 0]
    kx, ky, kz = np.meshgrid(g.k_int, g.k_int, np.arange(n // 2 + 1), indexing="ij")
    expect = (3 * np.abs(kx) < n) & (3 * np.abs(ky) < n) & (3 * kz < n)
    np.testing.assert_array_equal(m, expect)


@pytest.mark.parametrize("n", [8, 16, 32])
def test_none_mask_drops_only_nyquist(n):
    g = Grid(n, dealias="none")
    m = g.dealias_mask()
    assert m.sum() == (n - 1) ** 2 * (n // 2)
    assert not m[n // 2].any() and not m[:, n // 2].any() and not m[:, :, n // 2].any()
    assert m[0, 0, 0]


def test_wavenumbers_and_weights():
    g = Grid(8)
    np.testing.assert_array_equal(g.kx, [0, 1, 2, 3, -4, -3, -2, -1])
    np.testing.assert_array_equal(g.kz, [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(g.weight_z, [1, 2, 2, 2, 1])
    assert g.k2()[3, 4, 2] == 9 + 16 + 4
    assert g.spectral_shape == (8, 8, 5)
    assert Grid(8, dtype="float32").kx.dtype == np.float32


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_parseval_counting_weights(dtype):
    g = Grid(16, dtype=dtype)
    rng = np.random.default_rng(3)
    u = rng.standard_normal((3, 16, 16, 16))
    u_hat = np.fft.rfftn(u, axes=(1, 2, 3)) / 16 ** 3
    e_phys = 0.5 * np.mean((u ** 2).sum(axis=0))
    e_spec = 0.5 * float((g.weights() * (np.abs(u_hat) ** 2).sum(axis=0)).sum())
    assert abs(e_spec - e_phys) <= 1e-13 * e_phys
    np.testing.assert_allclose(u_hat[:, 0, 0, 0].real, u.mean(axis=(1, 2, 3)), atol=1e-15)


def test_shell_index():
    g = Grid(16)
    s = g.shell_index()
    assert s[0, 0, 0] == 0 and s[1, 1, 0] == 1 and s[1, 1, 1] == 2 and s[3, 4, 0] == 5
