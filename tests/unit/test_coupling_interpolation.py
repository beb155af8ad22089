"""Interpolation to particle centres: convergence order, node exactness, spectral u/omega/D/S."""
import numpy as np
import pytest

from turbagg.coupling import interpolation as itp
from turbagg.fluid.fft import make_backend

L = 2.0 * np.pi
SCHEMES = sorted(itp.INTERPOLATION_SCHEMES)


def _smooth(n):
    g = np.arange(n) * (L / n)
    return (np.sin(g)[:, None, None] * np.cos(2 * g)[None, :, None]
            * np.sin(g)[None, None, :])[None]


def _smooth_exact(x):
    return np.sin(x[:, 0]) * np.cos(2 * x[:, 1]) * np.sin(x[:, 2])


@pytest.mark.parametrize("scheme", SCHEMES)
def test_convergence_order(scheme):
    """RMS error on sin(x)cos(2y)sin(z) at N = 16, 32, 64 falls at the documented order."""
    x = np.random.default_rng(0).uniform(0.0, L, (2000, 3))
    exact = _smooth_exact(x)
    err = []
    for n in (16, 32, 64):
        v = itp.interpolate(_smooth(n), x, scheme)[:, 0]
        err.append(np.sqrt(np.mean((v - exact) ** 2)))
    observed = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    order = itp.INTERPOLATION_SCHEMES[scheme].order
    assert np.all(np.abs(observed - order) < 0.3), observed


@pytest.mark.parametrize("scheme", SCHEMES)
def test_exact_at_nodes_and_constants(scheme):
    rng = np.random.default_rng(1)
    n = 16
    f = rng.standard_normal((4, n, n, n))
    idx = rng.integers(0, n, (300, 3))
    x = idx * (L / n)
    v = itp.interpolate(f, x, scheme)
    np.testing.assert_allclose(v, f[:, idx[:, 0], idx[:, 1], idx[:, 2]].T, rtol=0, atol=1e-13)
    # node of index 0 reached from both sides of the periodic box
    x_edge = np.array([[0.0, 0.0, 0.0], [L, L, L], [-1e-17, L * (1 - 1e-17), 0.0]])
    np.testing.assert_allclose(itp.interpolate(f, x_edge, scheme),
                               np.tile(f[:, 0, 0, 0], (3, 1)), rtol=0, atol=1e-13)
    const = np.full((1, n, n, n), 2.5)
    xr = rng.uniform(-L, 2 * L, (500, 3))
    np.testing.assert_allclose(itp.interpolate(const, xr, scheme), 2.5, rtol=0, atol=1e-14)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_reproduces_polynomials_of_its_order(scheme):
    """Within one periodic cell, a polynomial of degree < order in each direction is exact
    (trilinear: bilinear terms; lagrange4: cubics)."""
    n = 32
    deg = itp.INTERPOLATION_SCHEMES[scheme].order - 1
    g = np.arange(n) * (L / n)
    f = ((g ** deg)[:, None, None] * (g ** deg)[None, :, None] + g[None, None, :])[None]
    x = np.random.default_rng(2).uniform(1.0, L - 1.0, (200, 3))  # away from the wrap
    exact = x[:, 0] ** deg * x[:, 1] ** deg + x[:, 2]
    np.testing.assert_allclose(itp.interpolate(f, x, scheme)[:, 0], exact, rtol=1e-11)


def test_node_major_layout_gives_identical_values():
    rng = np.random.default_rng(3)
    f = rng.standard_normal((6, 16, 16, 16))
    x = rng.uniform(0.0, L, (100, 3))
    for scheme in SCHEMES:
        np.testing.assert_array_equal(itp.interpolate(itp.to_node_major(f), x, scheme),
                                      itp.interpolate(f, x, scheme))


def test_unknown_scheme_and_bad_input():
    f = np.zeros((1, 8, 8, 8))
    with pytest.raises(ValueError, match="lagrange4"):
        itp.interpolate(f, np.zeros((1, 3)), "cubic")
    with pytest.raises(ValueError, match="finite"):
        itp.interpolate(f, np.full((1, 3), np.nan), "trilinear")
    with pytest.raises(ValueError, match=r"\(M, 3\)"):
        itp.interpolate(f, np.zeros((3,)), "trilinear")


# --- spectral helper: u, omega, D, S at particles ------------------------------------------------
def _abc_hat(n, a=1.0, b=0.7, c=0.4):
    """ABC (Beltrami) flow, omega = u:  u = (a sin z + c cos y, b sin x + a cos z,
    c sin y + b cos x)."""
    g = np.arange(n) * (L / n)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    u = np.stack([a * np.sin(Z) + c * np.cos(Y), b * np.sin(X) + a * np.cos(Z),
                  c * np.sin(Y) + b * np.cos(X)])
    fft = make_backend("numpy", n)
    return np.stack([fft.forward(u[i]) for i in range(3)]), fft, (a, b, c)


def _abc_gradient(x, a, b, c):
    """g[p, i, j] = du_i/dx_j of the ABC flow."""
    X, Y, Z = x.T
    g = np.zeros((x.shape[0], 3, 3))
    g[:, 0, 1] = -c * np.sin(Y)
    g[:, 0, 2] = a * np.cos(Z)
    g[:, 1, 0] = b * np.cos(X)
    g[:, 1, 2] = -a * np.sin(Z)
    g[:, 2, 0] = -b * np.sin(X)
    g[:, 2, 1] = c * np.cos(Y)
    return g


@pytest.mark.parametrize("scheme", SCHEMES)
def test_flow_at_particles_abc(scheme):
    n = 32
    u_hat, fft, (a, b, c) = _abc_hat(n)
    rng = np.random.default_rng(4)
    # at nodes: spectral derivatives are exact, interpolation is exact
    idx = rng.integers(0, n, (64, 3))
    xn = idx * (L / n)
    flow = itp.flow_at_particles(u_hat, xn, scheme, fft.backward)
    g = _abc_gradient(xn, a, b, c)
    d_exact = 0.5 * (g + g.transpose(0, 2, 1))
    np.testing.assert_allclose(flow.deformation, d_exact, rtol=0, atol=1e-12)
    np.testing.assert_allclose(flow.s, np.sqrt(2 * (d_exact ** 2).sum(axis=(1, 2))),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(flow.omega, flow.u, rtol=0, atol=1e-12)
    # anywhere: omega = u holds to round-off (same linear scheme on equal fields); D is
    # symmetric and traceless (div u = 0) to round-off
    x = rng.uniform(0.0, L, (500, 3))
    flow = itp.flow_at_particles(u_hat, x, scheme, fft.backward)
    np.testing.assert_allclose(flow.omega, flow.u, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(flow.deformation, flow.deformation.transpose(0, 2, 1))
    np.testing.assert_allclose(np.trace(flow.deformation, axis1=1, axis2=2), 0.0, atol=1e-12)
    g = _abc_gradient(x, a, b, c)
    tol = {"trilinear": 5e-3, "lagrange4": 5e-5}[scheme]  # O(dx^order) at N = 32
    np.testing.assert_allclose(flow.deformation, 0.5 * (g + g.transpose(0, 2, 1)), rtol=0,
                               atol=tol)


def test_velocity_vorticity_fields_match_gradient_fields():
    n = 16
    u_hat, fft, _ = _abc_hat(n)
    rng = np.random.default_rng(5)
    u_hat = u_hat + 0.01 * (rng.standard_normal(u_hat.shape)
                            + 1j * rng.standard_normal(u_hat.shape)) * (np.abs(u_hat) > 0)
    uw = itp.velocity_vorticity_fields(u_hat, fft.backward)
    grad = itp.velocity_gradient_fields(u_hat, fft.backward)
    assert uw.shape == (6, n, n, n) and grad.shape == (12, n, n, n)
    np.testing.assert_array_equal(uw[:3], grad[:3])
    gij = grad[3:].reshape(3, 3, n, n, n)
    curl = np.stack([gij[2, 1] - gij[1, 2], gij[0, 2] - gij[2, 0], gij[1, 0] - gij[0, 1]])
    np.testing.assert_allclose(uw[3:], curl, rtol=0, atol=1e-13)
    x = rng.uniform(0.0, L, (50, 3))
    flow = itp.sample_flow(grad, x, "lagrange4")
    np.testing.assert_allclose(flow.omega, itp.interpolate(uw, x, "lagrange4")[:, 3:],
                               rtol=0, atol=1e-13)


def test_flow_at_particles_row_by_row_is_the_twelve_field_flow_and_holds_a_third_of_the_grid():
    """flow_at_particles builds [u; grad u] one row [u_i; grad u_i] at a time: each component
    is interpolated alone either way, so the flow is the same bits as sample_flow of the 12
    fields; and the grid arrays it holds at once are 4 fields, not 12 (numpy's allocations are
    traced by tracemalloc)."""
    import tracemalloc

    n = 32
    u_hat, fft, _ = _abc_hat(n)
    rng = np.random.default_rng(6)
    u_hat = u_hat + 0.01 * (rng.standard_normal(u_hat.shape)
                            + 1j * rng.standard_normal(u_hat.shape)) * (np.abs(u_hat) > 0)
    x = rng.uniform(0.0, L, (200, 3))
    ref = itp.sample_flow(itp.velocity_gradient_fields(u_hat, fft.backward), x, "lagrange4")
    flow = itp.flow_at_particles(u_hat, x, "lagrange4", fft.backward)
    for name in ref._fields:
        np.testing.assert_array_equal(getattr(flow, name), getattr(ref, name))

    field = n ** 3 * 8
    peaks = {}
    for name, run in (("twelve", lambda: itp.sample_flow(itp.velocity_gradient_fields(u_hat, fft.backward), x,
                                                         "lagrange4")),
                      ("rows", lambda: itp.flow_at_particles(u_hat, x, "lagrange4", fft.backward))):
        tracemalloc.start()
        run()
        peaks[name] = tracemalloc.get_traced_memory()[1] / field
        tracemalloc.stop()
    # 12 fields plus the transforms' temporaries, against 4 plus the same temporaries
    assert peaks["twelve"] >= 12
    assert peaks["rows"] <= peaks["twelve"] - 7, peaks
