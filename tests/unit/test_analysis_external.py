"""Contacts inferred from touching, and the CSV / HDF5 readers, for input not produced by turbagg."""
import h5py
import numpy as np
import pytest

from turbagg.analysis import (
    TOUCH_RTOL,
    agglomerate_labels,
    infer_contacts,
    read_particles_csv,
    read_particles_hdf5,
    wrap_positions,
)

L = 2 * np.pi


def generated_configuration(rng, n_clusters=40, size=12, n_single=200):
    """Random branched clusters of exactly touching spheres with two radii, some straddling the
    periodic boundary, plus free particles kept clear of everything; returns x, radius, bonded pairs."""
    radii = (0.01, 0.02)
    xs, rs, bonds, off = [], [], [], 0
    for _ in range(n_clusters):
        x = [rng.uniform(0, L, 3)]
        r = [radii[rng.integers(2)]]
        for k in range(1, size):
            for _attempt in range(100):
                j = rng.integers(k)
                rk = radii[rng.integers(2)]
                d = rng.normal(size=3)
                cand = x[j] + (r[j] + rk) * d / np.linalg.norm(d)
                gaps = np.linalg.norm(np.array(x) - cand, axis=1) - (np.array(r) + rk)
                gaps[j] = np.inf
                if gaps.min() > 0.005:  # touches only its parent
                    break
            x.append(cand)
            r.append(rk)
            bonds.append((off + j, off + k))
        xs.append(np.array(x))
        rs.append(np.array(r))
        off += size
    x = np.concatenate(xs)
    rad = np.concatenate(rs)
    singles = []
    while len(singles) < n_single:
        p = rng.uniform(0, L, 3)
        d = np.linalg.norm((x - p) - L * np.round((x - p) / L), axis=1) - rad - 0.01
        if d.min() > 0.01:
            singles.append(p)
    x = np.concatenate([x, singles])
    rad = np.concatenate([rad, np.full(n_single, 0.01)])
    return x, rad, np.sort(np.array(bonds), axis=1)


def test_inferred_contacts_match_known_bonds():
    rng = np.random.default_rng(11)
    x, rad, bonds = generated_configuration(rng)
    # clusters are placed with overlap-free gaps ≥ 0.005 between non-bonded pairs, so any tolerance
    # between round-off and 0.005 recovers exactly the bonds
    xw = wrap_positions(x, L)
    assert np.any(np.abs(x - xw) > 0)  # some particles were outside: the clusters straddle the boundary
    got = infer_contacts(xw, rad, L, tolerance=1e-9)
    want = bonds[np.lexsort((bonds[:, 1], bonds[:, 0]))]
    assert np.array_equal(got, want)
    assert agglomerate_labels(len(x), got).max() == 39


def test_positions_at_the_box_edge_are_accepted():
    # np.mod(-1e-17, L) == L, which cKDTree(boxsize=L) rejects; wrapping must clamp it
    x = np.array([[-1e-17, 1.0, 1.0], [L - 0.015, 1.0, 1.0], [0.02, 1.0, 1.0]])
    assert np.mod(-1e-17, L) == L
    got = infer_contacts(x, 0.01, L, tolerance=1e-12)
    assert got.tolist() == [[0, 1], [0, 2]]


def test_tolerance_and_validation():
    x = np.array([[1.0, 1, 1], [1.021, 1, 1]])
    assert len(infer_contacts(x, 0.01, L)) == 0
    assert infer_contacts(x, 0.01, L, tolerance=0.002).tolist() == [[0, 1]]
    with pytest.raises(ValueError):
        infer_contacts(x, 0.01, L, tolerance=-1)
    with pytest.raises(ValueError, match="half the box"):
        infer_contacts(x, 2.0, L)


def test_csv_reader(tmp_path):
    p = tmp_path / "p.csv"
    p.write_text("x,y,z,radius,vx,vy,vz,note\n1,2,3,0.01,0.1,0.2,0.3,7\n4,5,6,0.02,0,0,0,8\n")
    d = read_particles_csv(p)
    assert d.x.tolist() == [[1, 2, 3], [4, 5, 6]]
    assert d.radius.tolist() == [0.01, 0.02]
    assert d.v[0].tolist() == [0.1, 0.2, 0.3] and d.u is None
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y\n1,2\n")
    with pytest.raises(ValueError, match="lacks"):
        read_particles_csv(bad)


def test_hdf5_reader(tmp_path):
    p = tmp_path / "p.h5"
    with h5py.File(p, "w") as f:
        g = f.create_group("snapshots/0")
        g["x"] = np.ones((4, 3))
        g["radius"] = np.full(4, 0.01)
        g["u_fluid"] = np.zeros((4, 3))
    d = read_particles_hdf5(p, "snapshots/0")
    assert d.x.shape == (4, 3) and d.u.shape == (4, 3) and d.v is None and d.strain_rate is None


def test_exactly_touching_spheres_touch_by_default():
    # chains at exactly r_i + r_j spacing along random directions, across the boundary: round-off
    # leaves about half of the pairs a few 1e-16 apart, which the default relative tolerance absorbs
    rng = np.random.default_rng(5)
    x, bonds = [], []
    for c in range(30):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        start = rng.uniform(0, L, 3)
        x += [start + 0.02 * j * d for j in range(6)]
        bonds += [(6 * c + j, 6 * c + j + 1) for j in range(5)]
    x = np.array([[float(repr(float(v))) for v in p] for p in wrap_positions(np.array(x), L)])
    b = np.array(bonds)
    gap = np.linalg.norm((x[b[:, 1]] - x[b[:, 0]]) - L * np.round((x[b[:, 1]] - x[b[:, 0]]) / L), axis=1) - 0.02
    assert np.sum(gap > 0) > 10 and np.abs(gap).max() < 1e-14  # the premise
    assert infer_contacts(x, 0.01, L).tolist() == b.tolist()
    assert len(infer_contacts(x, 0.01, L, rel_tolerance=0.0)) < len(b)  # what a zero tolerance gives
    assert TOUCH_RTOL == 1e-9
    # relative: the same spheres scaled by 1e3 (box too) still touch, a 1e-7 relative gap does not
    assert infer_contacts(x * 1e3, 10.0, L * 1e3).tolist() == b.tolist()
    y = np.array([[1.0, 1, 1], [1.0 + 0.02 * (1 + 1e-7), 1, 1]])
    assert len(infer_contacts(y, 0.01, L)) == 0
    with pytest.raises(ValueError, match="rel_tolerance"):
        infer_contacts(y, 0.01, L, rel_tolerance=-1e-9)
