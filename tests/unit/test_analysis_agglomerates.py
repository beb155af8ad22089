"""Agglomerate identification, unwrapping and per-agglomerate geometry (paper eq. 26, physics.md §4)."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from turbagg.analysis import (
    SPHERE_GYRATION_FACTOR,
    agglomerate_labels,
    agglomerate_table,
    unwrap_positions,
    wrap_positions,
)

L = 2 * np.pi
R_P = 0.01


def chain(n, start, direction, r=R_P):
    d = np.asarray(direction, float)
    d /= np.linalg.norm(d)
    return np.asarray(start, float) + 2 * r * np.arange(n)[:, None] * d


def chain_contacts(n, offset=0):
    i = np.arange(n - 1) + offset
    return np.c_[i, i + 1]


@pytest.mark.parametrize("n", [2, 3, 7, 50, 200])
def test_straight_chain_gyration_radius_exact(n):
    # centres at 2 r_p k, k = 0..n-1: R_gyr² = (2 r_p)² (n² − 1)/12, so R_gyr/r_p = ((n² − 1)/3)^½
    x = chain(n, [1.0, 2.0, 3.0], [1.0, 2.0, -0.5])
    tab = agglomerate_table(x, R_P, chain_contacts(n), L)
    assert tab.n.tolist() == [n]
    assert tab.r_gyr_over_rp[0] == pytest.approx(np.sqrt((n**2 - 1) / 3), rel=1e-12)
    r_eff = tab.r_gyr[0] / np.sqrt(2 / 5)
    assert tab.phi[0] == pytest.approx(n * (R_P / r_eff) ** 3, rel=1e-12)
    assert np.allclose(tab.centroid[0], x.mean(axis=0))


def random_agglomerate(rng, n, r=R_P):
    """A random branched agglomerate of touching spheres (each new one touches a random earlier one,
    overlaps with others are allowed: only the geometry of the centres matters here)."""
    x = np.zeros((n, 3))
    pairs = []
    for k in range(1, n):
        j = rng.integers(k)
        d = rng.normal(size=3)
        x[k] = x[j] + 2 * r * d / np.linalg.norm(d)
        pairs.append((j, k))
    return x, np.array(pairs, dtype=np.int64).reshape(-1, 2)


@pytest.mark.parametrize("seed", range(4))
def test_wrapped_agglomerate_matches_one_in_the_middle(seed):
    rng = np.random.default_rng(seed)
    x0, c = random_agglomerate(rng, 60)
    x0 -= x0.mean(axis=0)
    middle = x0 + L / 2
    # centred on a corner of the box: straddles the boundary along all three axes
    corner = wrap_positions(x0 + rng.normal(scale=1e-3, size=3), L)
    assert np.ptp(corner, axis=0).min() > L / 2  # really split across the boundary
    perm = rng.permutation(len(x0))  # and with particle order and contact order shuffled
    inv = np.argsort(perm)
    a = agglomerate_table(middle, R_P, c, L)
    b = agglomerate_table(corner[perm], R_P, inv[c][rng.permutation(len(c))], L)
    assert a.n.tolist() == b.n.tolist() == [60]
    assert b.r_gyr[0] == pytest.approx(a.r_gyr[0], rel=1e-10)
    assert b.phi[0] == pytest.approx(a.phi[0], rel=1e-10)
    assert not a.spanning[0] and not b.spanning[0]
    shift = np.mod(b.centroid[0] - (a.centroid[0] - L / 2) + L / 2, L) - L / 2  # both at ~0 mod L
    assert np.all(np.abs(shift) < 5e-3) and np.all((b.centroid >= 0) & (b.centroid < L))


def test_phi_uses_papers_gyration_factor_and_polydisperse_volume():
    x = np.array([[1.0, 1, 1], [1.03, 1, 1]])
    rad = np.array([0.01, 0.02])
    tab = agglomerate_table(x, rad, [[0, 1]], L, r_p=0.01)
    r_eff = 0.015 / SPHERE_GYRATION_FACTOR
    assert tab.phi[0] == pytest.approx((0.01**3 + 0.02**3) / r_eff**3)
    assert tab.r_gyr_over_rp[0] == pytest.approx(1.5)


def test_ids_ordered_by_size_and_singles_excluded():
    xs = [chain(3, [1, 1, 1], [1, 0, 0]), chain(5, [2, 2, 2], [0, 1, 0]), chain(1, [3, 3, 3], [1, 0, 0])]
    x = np.concatenate(xs)
    c = np.concatenate([chain_contacts(3), chain_contacts(5, 3)])
    tab = agglomerate_table(x, R_P, c, L)
    assert tab.n.tolist() == [5, 3]
    assert tab.labels.tolist() == [1, 1, 1, 0, 0, 0, 0, 0, -1]
    assert tab.largest(5).tolist() == [0, 1]


def test_box_spanning_agglomerate_is_flagged():
    n = int(round(L / (2 * R_P * 1.0)))  # a ring of contacts closing on itself through the boundary
    x = np.c_[np.linspace(0, L, n, endpoint=False), np.full(n, 1.0), np.full(n, 1.0)]
    c = np.r_[chain_contacts(n), [[n - 1, 0]]]
    tab = agglomerate_table(x, L / n / 2, c, L)
    assert tab.spanning.tolist() == [True]


def test_bad_contacts_rejected():
    with pytest.raises(ValueError, match="range"):
        agglomerate_labels(3, [[0, 3]])
    with pytest.raises(ValueError, match="shape"):
        agglomerate_labels(3, [[0, 1, 2]])


def union_find_partition(n, edges):
    parent = list(range(n))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in edges:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    return np.array([find(i) for i in range(n)])


def canonical(labels):
    """Map each element to the smallest index sharing its label (label-name independent)."""
    labels = np.asarray(labels)
    out = np.empty(len(labels), dtype=np.int64)
    for lab in np.unique(labels):
        idx = np.flatnonzero(labels == lab)
        out[idx] = idx.min()
    return out


graphs = st.integers(1, 40).flatmap(
    lambda n: st.tuples(
        st.just(n), st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=3 * n)
    )
)


@settings(deadline=None, max_examples=150)
@given(graphs)
def test_components_match_scipy_and_union_find(graph):
    n, edges = graph
    e = np.array(edges, dtype=np.int64).reshape(-1, 2)
    labels = agglomerate_labels(n, e, min_size=1)
    ref_uf = union_find_partition(n, edges)
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, ref_sp = connected_components(g, directed=False)
    assert np.array_equal(canonical(labels), ref_uf)
    assert np.array_equal(canonical(labels), canonical(ref_sp))
    sizes = np.bincount(labels)
    assert np.all(np.diff(sizes) <= 0)  # ids by decreasing size
    # min_size=2 keeps exactly the non-singleton components
    lab2 = agglomerate_labels(n, e, min_size=2)
    assert np.array_equal(lab2 >= 0, sizes[labels] >= 2)


@settings(deadline=None, max_examples=60)
@given(st.integers(0, 2**32 - 1), st.integers(2, 80), st.integers(1, 4))
def test_unwrap_recovers_shape_up_to_a_box_shift(seed, n, n_clusters):
    rng = np.random.default_rng(seed)
    xs, cs, off = [], [], 0
    for _ in range(n_clusters):
        x, c = random_agglomerate(rng, n, r=0.05)
        xs.append(x + rng.uniform(0, L, 3))
        cs.append(c + off)
        off += n
    truth = np.concatenate(xs)
    c = np.concatenate(cs)
    xu = unwrap_positions(wrap_positions(truth, L), c, L)
    diff = xu - truth
    for k in range(n_clusters):
        d = diff[k * n:(k + 1) * n]
        assert np.allclose(d, d[0], atol=1e-9)
        assert np.allclose(d[0] / L, np.round(d[0] / L), atol=1e-9)
