"""The neighbour list and its rebuild on the cuda backend against the CPU's: the same pairs in
the same order, and the same rows carried by key (bit for bit: integer work and copies; the
pairs' radius-only constants are the CPU's own, computed on the host)."""
import copy

import numpy as np
import pytest

from turbagg.particles.neighbors import build_neighbor_list


def _lists_equal(got, want, host):
    for name in ("pi", "pj", "keys", "row_ptr", "col_ptr", "col_pair", "x_ref"):
        np.testing.assert_array_equal(host(getattr(got, name)), getattr(want, name), err_msg=name)
    assert (got.gap, got.skin, got.n_cells) == (want.gap, want.skin, want.n_cells)


@pytest.mark.parametrize("box, n", [(1.0, 3000), (0.1, 100)], ids=["cells", "all-pairs"])
def test_the_device_list_is_the_cpus(cuda_backend, box, n):
    """A gas of uneven spheres: the cell search (box 1) and the all-pairs search (box 0.1, too
    small for three cells per side), with some particles in no pair at all."""
    from turbagg.backends import cuda_neighbors

    rng = np.random.default_rng(3)
    x = rng.random((n, 3)) * box
    r = rng.uniform(0.01, 0.02, n)
    want = build_neighbor_list(x, r, box, 0.001, 0.004)
    dev, host = cuda_backend.to_device, cuda_backend.to_host
    got = cuda_neighbors.build_neighbor_list(cuda_backend.xp, dev(x), dev(r), box, 0.001, 0.004)
    assert (want.n_cells >= 3) == (box == 1.0) and want.n_pairs > 50
    assert np.diff(want.row_ptr).min() == 0  # rows without pairs
    _lists_equal(got, want, host)


@pytest.mark.parametrize("n", [0, 1, 40])
def test_a_list_without_pairs(cuda_backend, n):
    """No particles, one, and a gas too dilute for any pair: an empty list, every row empty."""
    from turbagg.backends import cuda_neighbors

    x = np.random.default_rng(4).random((n, 3)) * 10.0
    r = np.full(n, 0.01)
    want = build_neighbor_list(x, r, 10.0, 0.001, 0.004)
    dev, host = cuda_backend.to_device, cuda_backend.to_host
    got = cuda_neighbors.build_neighbor_list(cuda_backend.xp, dev(x), dev(r), 10.0, 0.001, 0.004)
    assert want.n_pairs == 0 and got.n_pairs == 0
    _lists_equal(got, want, host)


@pytest.fixture(scope="module")
def bonded_cluster():
    """Agglomerates of case 2's material advanced a few sub-steps on the CPU, so that the list
    holds live histories and pair results."""
    from test_cuda_particles import agglomerated_dem

    return agglomerated_dem()


def test_the_device_rebuild_carries_the_cpus_rows(cuda_backend, bonded_cluster):
    """Particles moved by up to a fifth of the skin: the rebuilt list, its history, pair
    results and scales equal the CPU's rebuild (contacts.rebuild); then one bonded particle
    taken out of its partners' reach raises on both backends."""
    from turbagg.backends import cuda_neighbors
    from turbagg.particles.contacts import rebuild
    from turbagg.particles.records import pair_arrays

    dem, _ = bonded_cluster
    state, cs = copy.deepcopy(dem.state), copy.deepcopy(dem.contacts)
    rng = np.random.default_rng(5)
    state.x[:] = np.mod(state.x + rng.uniform(-0.2, 0.2, state.x.shape) * cs.skin, state.box)
    dev, host, xp = cuda_backend.to_device, cuda_backend.to_host, cuda_backend.xp
    nl = copy.copy(cs.nlist)
    for name in ("pi", "pj", "keys", "row_ptr", "col_ptr", "col_pair", "x_ref"):
        setattr(nl, name, dev(getattr(nl, name)))
    pa = pair_arrays(cs)
    pa = type(pa)(*(dev(a) for a in pa))
    old_pairs = cs.nlist.n_pairs
    rebuild(cs, state)
    scales_of = cuda_neighbors.scales_on_host(state.radius, cs.law.params, host, dev)
    new, pl, arrays = cuda_neighbors.rebuild_pairs(xp, dev(state.x), dev(state.radius), state.box, cs.gap, cs.skin,
                                                   nl, pa, scales_of)
    assert new.n_pairs != old_pairs  # the list changed
    _lists_equal(new, cs.nlist, host)
    np.testing.assert_array_equal(host(pl.pi), cs.nlist.pi)
    for name in ("hist", "scales", "f_pair", "ti_pair", "tj_pair"):
        np.testing.assert_array_equal(host(getattr(arrays, name)), getattr(cs, name), err_msg=name)
    assert (cs.hist[:, 8] != 0).sum() > 400 and np.abs(cs.f_pair).sum() > 0  # bonds and results carried

    far = int(cs.nlist.pi[np.flatnonzero(cs.hist[:, 8] != 0)[0]])
    state.x[far] = np.mod(state.x[far] + 0.25 * state.box, state.box)
    nl2 = copy.copy(cs.nlist)
    for name in ("pi", "pj", "keys", "row_ptr", "col_ptr", "col_pair", "x_ref"):
        setattr(nl2, name, dev(getattr(nl2, name)))
    pa2 = type(arrays)(*(dev(host(a)) for a in arrays))
    with pytest.raises(ValueError, match="bonded pair key"):
        cuda_neighbors.rebuild_pairs(xp, dev(state.x), dev(state.radius), state.box, cs.gap, cs.skin, nl2, pa2,
                                     scales_of)
    with pytest.raises(ValueError, match="bonded pair key"):
        rebuild(cs, state)


PTX_CHECK = r"""
import numba
import numpy as np
from numba.cuda import compile_ptx

from turbagg.backends import cuda_neighbors

t = numba.typeof
a3, f1, i1 = np.zeros((4, 3)), np.zeros(4), np.zeros(4, np.int64)
k = cuda_neighbors.KERNELS
compile_ptx(k["cells"], tuple(map(t, (a3, 1.0, 4, i1))), cc=(9, 0))
compile_ptx(k["scan_cells"], tuple(map(t, ((a3, f1, i1, np.zeros(65, np.int64), i1, np.zeros(5, np.int64), i1), 1.0,
                                           0.1, 4, True, i1))), cc=(9, 0))
compile_ptx(k["scan_all"], tuple(map(t, ((a3, f1, np.zeros(5, np.int64), i1), 1.0, 0.1, True, i1))), cc=(9, 0))
print("compiled", len(k), "kernels")
"""


def test_kernels_compile_for_a_device():
    """Types and compiles every kernel to PTX for compute capability 9.0 (no GPU needed)."""
    from conftest import compile_for_device

    assert "compiled 3 kernels" in compile_for_device(PTX_CHECK)
