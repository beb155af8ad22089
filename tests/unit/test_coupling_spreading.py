"""Force spreading: exact force conservation, Roma first moment, partition of unity."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from turbagg.coupling import spreading as sp
from turbagg.coupling.stencil import locate

L = 2.0 * np.pi
KERNELS = sorted(sp.SPREADING_KERNELS)

coords = st.floats(-L, 2 * L, allow_nan=False, allow_infinity=False)
forces_ = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(deadline=None, max_examples=60)
@given(data=st.data(), m=st.integers(1, 40), n=st.sampled_from([8, 10, 16]),
       kernel=st.sampled_from(KERNELS), parallel=st.booleans())
def test_total_force_conserved(data, m, n, kernel, parallel):
    x = data.draw(arrays(np.float64, (m, 3), elements=coords))
    f = data.draw(arrays(np.float64, (m, 3), elements=forces_))
    grid = sp.spread_forces(x, f, n, kernel, parallel=parallel)
    total = grid.sum(axis=(1, 2, 3)) * (L / n) ** 3
    scale = np.abs(f).sum(axis=0) + 1e-300
    np.testing.assert_allclose(total, f.sum(axis=0), rtol=0, atol=1e-13 * scale.max())


def _first_moment(x, n, kernel):
    """sum over the stencil of (x_node - X) w, minimum image, per particle and axis (M, 3)."""
    st_ = sp.get_kernel(kernel)
    base, w = locate(x, n, st_)
    dx = L / n
    nodes = (base[:, :, None] + np.arange(st_.width)) * dx  # unwrapped node coordinates
    r = nodes - x[:, :, None]
    r -= L * np.floor(r / L + 0.5)  # periodic minimum image
    return (r * w).sum(axis=2), w.sum(axis=2)


@settings(deadline=None, max_examples=50)
@given(x=arrays(np.float64, (20, 3), elements=coords), n=st.sampled_from([8, 16, 32]))
def test_roma_first_moment_and_partition_of_unity(x, n):
    moment, unity = _first_moment(x, n, "roma")
    np.testing.assert_allclose(unity, 1.0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(moment, 0.0, rtol=0, atol=1e-13 * L / n)


def test_uniform_conserves_force_not_first_moment():
    rng = np.random.default_rng(0)
    n = 16
    x = rng.uniform(0.0, L, (200, 3))
    moment, unity = _first_moment(x, n, "uniform")
    np.testing.assert_allclose(unity, 1.0, rtol=0, atol=1e-15)
    # sum (x_node - X) w = x_nearest - X: up to dx/2, zero only on a node (physics.md [fix])
    nearest = np.round(x / (L / n)) * (L / n)
    np.testing.assert_allclose(moment, nearest - x, rtol=0, atol=1e-13)
    assert np.abs(moment).max() > 0.4 * L / n


def test_roma_conserves_torque_of_spread_forces():
    """With the first moment conserved, sum_nodes r_node x f dx^3 = sum X x F (box-centred
    particles so that the periodic images play no part)."""
    rng = np.random.default_rng(1)
    n = 32
    x = rng.uniform(2.0, L - 2.0, (50, 3))
    f = rng.standard_normal((50, 3))
    grid = sp.spread_forces(x, f, n, "roma")
    g = np.arange(n) * (L / n)
    r = np.stack(np.meshgrid(g, g, g, indexing="ij"))
    torque_grid = np.cross(r, grid, axis=0).sum(axis=(1, 2, 3)) * (L / n) ** 3
    np.testing.assert_allclose(torque_grid, np.cross(x, f).sum(axis=0), rtol=0, atol=1e-11)
    uni = sp.spread_forces(x, f, n, "uniform")
    torque_uni = np.cross(r, uni, axis=0).sum(axis=(1, 2, 3)) * (L / n) ** 3
    assert np.abs(torque_uni - np.cross(x, f).sum(axis=0)).max() > 1e-3


@pytest.mark.parametrize("kernel", KERNELS)
def test_single_particle_on_node(kernel):
    n = 16
    dx = L / n
    x = np.array([[3 * dx, 5 * dx, 0.0]])
    grid = sp.spread_forces(x, np.array([[1.0, 0.0, 0.0]]), n, kernel)
    assert np.count_nonzero(grid[0]) == 27 and not grid[1:].any()
    phi = {"roma": np.array([1 / 6, 2 / 3, 1 / 6]), "uniform": np.full(3, 1 / 3)}[kernel]
    block = grid[0][2:5, 4:7][:, :, [15, 0, 1]] * dx ** 3
    np.testing.assert_allclose(block, np.einsum("i,j,k->ijk", phi, phi, phi), rtol=1e-14)


def test_parallel_and_serial_agree_and_add_accumulates():
    rng = np.random.default_rng(2)
    n, m = 24, 4000
    x = rng.uniform(0.0, L, (m, 3))
    f = rng.standard_normal((m, 3))
    for kernel in KERNELS:
        a = sp.spread_forces(x, f, n, kernel, parallel=True)
        b = sp.spread_forces(x, f, n, kernel, parallel=False)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * np.abs(b).max())
        c = sp.spread_forces(x[:1000], f[:1000], n, kernel)
        sp.spread_add(c, x[1000:], 2.0 * f[1000:], kernel, scale=0.5)
        np.testing.assert_allclose(c, a, rtol=0, atol=1e-13 * np.abs(a).max())


def test_bad_inputs():
    with pytest.raises(ValueError, match="roma"):
        sp.spread_forces(np.zeros((1, 3)), np.zeros((1, 3)), 8, "gaussian")
    with pytest.raises(ValueError, match="must both be"):
        sp.spread_forces(np.zeros((2, 3)), np.zeros((1, 3)), 8)
    with pytest.raises(ValueError, match="C-contiguous float64"):
        sp.spread_add(np.zeros((3, 8, 8, 8), dtype=np.float32), np.zeros((1, 3)),
                      np.zeros((1, 3)))
