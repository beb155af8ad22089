"""Local volume fraction at particles (physics.md [choice]) against brute force."""
import numpy as np
import pytest

from turbagg.coupling import reference
from turbagg.coupling import volume_fraction as vf

L = 2.0 * np.pi


def _brute(x, radius, factor, box=L):
    m = x.shape[0]
    d = x[None, :, :] - x[:, None, :]
    d -= box * np.floor(d / box + 0.5)
    dist2 = (d * d).sum(axis=2)
    r_phi = factor * radius
    inside = (dist2 <= r_phi[:, None] ** 2) & ~np.eye(m, dtype=bool)
    return (inside * radius[None, :] ** 3).sum(axis=1) / r_phi**3


@pytest.mark.parametrize("seed", range(4))
def test_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    m = 400
    # clustered near the box corner so that many pairs cross the periodic boundary
    x = np.mod(rng.normal(0.0, 0.25, (m, 3)), L)
    radius = rng.uniform(0.02, 0.05, m) if seed % 2 else np.full(m, 0.04)
    phi = vf.local_volume_fraction(x, radius)
    ref = _brute(x, radius, vf.R_PHI_FACTOR)
    assert (ref > 0).sum() > m // 4  # the test exercises neighbours
    np.testing.assert_allclose(phi, ref, rtol=1e-13, atol=0)
    # the k-d tree twin
    np.testing.assert_allclose(reference.local_volume_fraction(x, radius), ref, rtol=1e-13,
                               atol=0)


@pytest.mark.parametrize("radius", [0.7, 0.5, 0.002])
def test_cell_list_edge_sizes(radius):
    """One cell (ball > box/3), exactly three cells, and the capped cell count (tiny balls)."""
    rng = np.random.default_rng(7)
    m = 300
    x = rng.uniform(0.0, L, (m, 3)) if radius > 0.1 else rng.normal(1.0, 0.01, (m, 3))
    r = np.full(m, radius)
    factor = 4.0 if radius < 0.6 else 4.4
    ref = _brute(x, r, factor)
    assert ref.max() > 0
    np.testing.assert_allclose(vf.local_volume_fraction(x, r, factor), ref, rtol=1e-13, atol=0)


def test_isolated_particles_have_zero_fraction():
    g = (np.arange(6) + 0.5) * (L / 6)
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    phi = vf.local_volume_fraction(x, 0.05)
    assert phi.shape == (216,) and np.all(phi == 0.0)
    assert vf.local_volume_fraction(x[:1], 0.05)[0] == 0.0


def test_touching_pair_value_and_periodic_image():
    r = 0.03
    x = np.array([[1e-4, 1.0, 1.0], [L - 2 * r + 1e-4 + 1e-9, 1.0, 1.0]])  # touching across x = 0
    phi = vf.local_volume_fraction(x, r)
    np.testing.assert_allclose(phi, (1.0 / 4.0) ** 3, rtol=1e-14)  # r^3 / (4r)^3


def test_wrapping_clamps_box_edge():
    x = np.array([[-1e-17, 0.5, 0.5], [0.05, 0.5, 0.5], [3 * L + 0.1, -L + 0.5, 0.5]])
    w = vf.wrap_positions(x)
    assert np.all((w >= 0) & (w < L))
    phi = vf.local_volume_fraction(x, 0.02)
    np.testing.assert_allclose(phi, _brute(w, np.full(3, 0.02), 4.0), rtol=1e-14)


def test_bad_radius_rejected():
    with pytest.raises(ValueError, match="half the box"):
        vf.local_volume_fraction(np.zeros((2, 3)), 1.0)
    with pytest.raises(ValueError, match="> 0"):
        vf.local_volume_fraction(np.zeros((2, 3)), 0.0)


@pytest.mark.parametrize("shares", [2, 3, 7])
def test_shares_cover_the_particles_once_with_the_whole_values(shares):
    """``share=(k, K)``: the K shares (the MPI ranks', summed over them) hold every particle's
    phi exactly once, each the whole computation's value bit for bit."""
    rng = np.random.default_rng(5)
    x = np.mod(rng.normal(0.0, 0.3, (500, 3)), L)
    radius = rng.uniform(0.02, 0.05, 500)
    whole = vf.local_volume_fraction(x, radius)
    parts = [vf.local_volume_fraction(x, radius, share=(k, shares)) for k in range(shares)]
    computed = sum((p != 0).astype(int) for p in parts)
    assert computed.max() == 1 and (computed == (whole != 0)).all()
    np.testing.assert_array_equal(sum(parts), whole)


@pytest.mark.parametrize("nc_radius", [(4, 0.39), (5, 0.3), (18, 0.05)])
def test_cell_images_are_the_pair_minimum_images_bit_for_bit(nc_radius):
    """With nc >= 4 cells per side, each neighbour cell's periodic image gives every pair within
    R_phi the same separation as the pair's own minimum image: phi is the same bits both ways.
    Particles on cell faces, the box faces and R_phi apart put pairs at the edges of the test."""
    nc_want, radius = nc_radius
    rng = np.random.default_rng(nc_want)
    m = 600
    w = L / nc_want
    x = rng.uniform(0.0, L, (m, 3))
    face = rng.integers(0, nc_want + 1, (m // 3, 3)) * w  # on cell and box faces (L wraps to 0)
    x[: m // 3] = np.mod(face + rng.uniform(-1e-12, 1e-12, face.shape), L)
    x[m // 3: m // 3 + 50] = x[:50] + np.array([4.0 * radius, 0.0, 0.0])  # exactly R_phi apart
    r = np.full(m, radius)
    xw, r, r_phi = vf.check_inputs(x, r, vf.R_PHI_FACTOR, L)
    nc = vf.cells_per_side(float(r_phi.max()), m, L)
    assert nc == nc_want and vf.cell_images(nc)
    start, order, cell = vf._cell_sort(xw, L, nc)
    phi = {}
    for by_cell in (False, True):
        phi[by_cell] = np.zeros(m)
        vf._phi_kernel(xw, r, r_phi, L, nc, cell, start, order, phi[by_cell], 0, m, by_cell)
    assert (phi[False] > 0).sum() > m // 10
    np.testing.assert_array_equal(phi[True], phi[False])
    np.testing.assert_allclose(phi[True], _brute(xw, r, vf.R_PHI_FACTOR), rtol=1e-13, atol=0)


def test_a_slab_with_its_neighbours_on_the_whole_sets_cells_has_the_whole_bits():
    """phi of the particles of a slab, computed over them and every particle within R_phi of
    the slab (in index order, as an MPI rank holds its owned particles and ghosts) on the whole
    set's cells per side, is the whole set's phi bit for bit. Polydisperse radii make the sum
    order matter: on the cells of the subset alone (fewer particles, fewer cells here) the
    values differ in the last bits."""
    rng = np.random.default_rng(5)
    box, factor = 2 * np.pi, 4.0
    x = rng.uniform(0.0, box, (25000, 3))  # about 3 neighbours per ball
    radius = rng.uniform(0.03, 0.05, 25000)
    whole = vf.local_volume_fraction(x, radius, factor, box)
    r_phi = factor * radius.max()
    slab = (x[:, 0] >= 1.0) & (x[:, 0] < 1.1)
    held = np.flatnonzero((x[:, 0] >= 1.0 - r_phi) & (x[:, 0] < 1.1 + r_phi))  # index order
    cells = vf.cells_per_side(r_phi, x.shape[0], box)
    assert vf.cells_per_side(r_phi, held.size, box) != cells
    mine = slab[held]
    part = vf.local_volume_fraction(x[held], radius[held], factor, box, cells=cells)
    np.testing.assert_array_equal(part[mine].view(np.int64), whole[held[mine]].view(np.int64))
    own_cells = vf.local_volume_fraction(x[held], radius[held], factor, box)
    assert not np.array_equal(own_cells[mine], whole[held[mine]])
    np.testing.assert_allclose(own_cells[mine], whole[held[mine]], rtol=1e-14)


@pytest.mark.parametrize("cells", [0, 2, 100])
def test_cells_too_small_or_too_few_are_refused(cells):
    x = np.random.default_rng(1).uniform(0.0, 2 * np.pi, (50, 3))
    with pytest.raises(ValueError, match="cells"):
        vf.local_volume_fraction(x, 0.05, 4.0, cells=cells)
