"""Every numba kernel of turbagg.coupling agrees with its NumPy twin (coupling/reference.py)."""
import numba
import numpy as np
import pytest

from turbagg.backends.cpu import set_threads
from turbagg.coupling import forces, kernels, reference
from turbagg.coupling.interpolation import INTERPOLATION_SCHEMES, interpolate
from turbagg.coupling.spreading import SPREADING_KERNELS, _slabs
from turbagg.coupling.stencil import locate

STENCILS = {**INTERPOLATION_SCHEMES, **SPREADING_KERNELS}
L = 2.0 * np.pi


def _points(rng, m):
    x = rng.uniform(0.0, L, (m, 3))
    x[:5] = rng.integers(0, 16, (5, 3)) * (L / 16)  # on nodes (for n = 16)
    x[5] = [0.0, L, -1e-17]                          # box edges
    x[6] = [-0.3, 7.5, 13.0]                         # unwrapped positions
    return x


def test_tables_cover_reference():
    assert set(STENCILS) == set(reference.STENCILS)


@pytest.mark.parametrize("name", sorted(STENCILS))
def test_locate_matches_reference(name):
    rng = np.random.default_rng(0)
    x = _points(rng, 300)
    for n in (8, 16, 18):
        base, w = locate(x, n, STENCILS[name])
        base_r, w_r = reference.locate(x, n, name)
        np.testing.assert_array_equal(base, base_r)
        np.testing.assert_allclose(w, w_r, rtol=0, atol=1e-15)
        assert base.min() >= 0 and base.max() < n


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("name", sorted(INTERPOLATION_SCHEMES))
def test_gather_matches_reference(name, dtype):
    rng = np.random.default_rng(1)
    n, m = 16, 400
    x = _points(rng, m)
    fields = rng.standard_normal((5, n, n, n)).astype(dtype)
    base, w = locate(x, n, STENCILS[name])
    order = rng.permutation(m)  # visiting order must not matter
    out = np.empty((m, 5))
    out_r = np.empty((m, 5))
    kernels.gather(fields, base, w, order, out)
    reference.gather(fields, base, w, out_r)
    np.testing.assert_allclose(out, out_r, rtol=0, atol=1e-14)
    # a strided (node-major) view gives the same values
    nm = np.moveaxis(np.ascontiguousarray(np.moveaxis(fields, 0, -1)), -1, 0)
    out2 = np.empty((m, 5))
    kernels.gather(nm, base, w, order, out2)
    np.testing.assert_array_equal(out2, out)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("name", sorted(INTERPOLATION_SCHEMES))
def test_gather6_node_major_is_gather(name, dtype):
    """The register-accumulating kernel for 6 node-major fields gives the generic kernel's bits
    (same terms, same order), and ``interpolate`` picks it only for that layout."""
    rng = np.random.default_rng(4)
    n, m = 16, 400
    x = _points(rng, m)
    nm = rng.standard_normal((n, n, n, 6)).astype(dtype)
    fields = np.moveaxis(nm, -1, 0)
    base, w = locate(x, n, STENCILS[name])
    order = rng.permutation(m)
    out, out6 = np.empty((m, 6)), np.empty((m, 6))
    kernels.gather(fields, base, w, order, out)
    kernels.gather6_node_major(nm, base, w, order, out6)
    np.testing.assert_array_equal(out6, out)
    out_r = np.empty((m, 6))
    reference.gather(fields, base, w, out_r)
    np.testing.assert_allclose(out6, out_r, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(interpolate(fields, x, name), out)
    # component-major memory takes the generic kernel, with the same values
    np.testing.assert_array_equal(interpolate(np.ascontiguousarray(fields), x, name), out)


@pytest.mark.parametrize("name", sorted(SPREADING_KERNELS))
def test_scatter_matches_reference(name):
    rng = np.random.default_rng(2)
    n, m = 16, 500
    x = _points(rng, m)
    force = rng.standard_normal((m, 3))
    base, w = locate(x, n, STENCILS[name])
    g_nb = np.zeros((3, n, n, n))
    g_np = np.zeros((3, n, n, n))
    kernels.scatter_serial(g_nb, base, w, force, 0.7)
    reference.scatter_serial(g_np, base, w, force, 0.7)
    np.testing.assert_array_equal(g_nb, g_np)  # same terms, same order
    n_slabs, width = _slabs(n, 3)
    order, start = kernels.column_order(base, n, n_slabs, width)
    g_par = np.zeros((3, n, n, n))
    kernels.scatter_slabs(g_par, base, w, force, 0.7, order, start)
    np.testing.assert_allclose(g_par, g_np, rtol=0, atol=1e-14 * np.abs(g_np).max())


def test_scatter_slabs_independent_of_thread_count():
    rng = np.random.default_rng(3)
    n, m = 18, 3000
    x = rng.uniform(0.0, L, (m, 3))
    force = rng.standard_normal((m, 3))
    base, w = locate(x, n, SPREADING_KERNELS["roma"])
    n_slabs, width = _slabs(n, 3)
    order, start = kernels.column_order(base, n, n_slabs, width)
    grids = []
    prev = numba.get_num_threads()
    for threads in (1, numba.config.NUMBA_NUM_THREADS):
        set_threads(threads)
        try:
            g = np.zeros((3, n, n, n))
            kernels.scatter_slabs(g, base, w, force, 1.0, order, start)
        finally:
            numba.set_num_threads(prev)
        grids.append(g)
    np.testing.assert_array_equal(grids[0], grids[1])


def test_column_order_is_a_stable_sort():
    rng = np.random.default_rng(4)
    n = 16
    base = rng.integers(0, n, (200, 3))
    n_slabs, width = _slabs(n, 3)
    order, start = kernels.column_order(base, n, n_slabs, width)
    assert sorted(order) == list(range(200))
    slab = np.minimum(base[:, 0] // width, n_slabs - 1)
    key = slab * n + base[:, 1]
    np.testing.assert_array_equal(order, np.argsort(key, kind="stable"))
    for k in range(n_slabs):
        assert np.all(slab[order[start[k]:start[k + 1]]] == k)


def test_fill_zero():
    g = np.random.default_rng(5).standard_normal((3, 8, 8, 8))
    kernels.fill_zero(g)
    assert not g.any()


@pytest.mark.parametrize("switches", [
    (True, True, True, True, True), (True, False, True, True, True),
    (True, True, False, False, False), (False, False, True, True, True),
    (False, False, False, False, False)])
def test_fluid_forces_match_reference(switches):
    rng = np.random.default_rng(6)
    m = 257
    u, w, v, om = (rng.standard_normal((m, 3)) for _ in range(4))
    w[:3] = 0.0   # Saffman limit at zero vorticity
    v[3] = u[3]   # zero slip: Re_p = 0
    d = rng.uniform(0.01, 0.1, m)
    phi = rng.uniform(0.0, 0.6, m)
    phi[:10] = 0.0
    args = (u, w, v, om, d, phi, (0.001, 1.3) + switches)
    f_nb, m_nb = np.empty((m, 3)), np.empty((m, 3))
    f_np, m_np = np.empty((m, 3)), np.empty((m, 3))
    forces.fluid_forces_kernel(*args, f_nb, m_nb)
    reference.fluid_forces(*args, f_np, m_np)
    for a, b in ((f_nb, f_np), (m_nb, m_np)):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13 * max(np.abs(b).max(), 1e-300))


def test_crowding_point_functions_match_reference():
    re_p = np.concatenate([[0.0, 1e-300, 1e-8, 10**1.5, 1e6, 1e300], np.logspace(-3, 5, 50)])
    phi = np.linspace(0.0, 0.7, re_p.size)
    zeta = np.array([forces.di_felice_zeta(r) for r in re_p])
    f = np.array([forces.crowding_factor(p, r) for p, r in zip(phi, re_p)])
    np.testing.assert_allclose(zeta, reference.di_felice_zeta(re_p), rtol=1e-15)
    np.testing.assert_allclose(f, reference.crowding_factor(phi, re_p), rtol=1e-14)
