"""The coupling's interpolation and spreading on x-slabs of the grid (turbagg.backends.mpi_coupling)
on 1, 2 and 3 MPI ranks against one process's: tests/mpi/coupling_ranks.py, with slabs of
unequal plane counts and particles on and one ulp either side of every slab edge; every
particle on every rank (coupling_kernels), and each held by one rank, some up to 1.7 grid
spacings outside its slab (SlabCoupling, as a decomposition of the particles holds them).

Measures:
- interpolation: bit for bit (each particle's stencil is summed by the rank whose slab holds
  its centre, from the same field values in the same order as in one process, and the other
  ranks add exact zeros);
- spreading: the grid to 1e-14 of its largest entry and each component's total to 1e-14 of the
  largest total (the ghost planes' contributions are added in another order than one process
  adds them: round-off of a few terms per node, 1.6e-16 seen).
Checked as not vacuous: with the ghost planes below a slab left at zero, both interpolation
checks fail (trilinear too, whose stencil reaches below its slab only for a centre on the edge
whose X / h rounds below it); with the ghost planes below a slab not folded back, the spreading
grid differs by 18 % of its largest entry; for the particles held outside their slab, without
the ghost planes that grow to reach them, the stencil check stops the run with its message.
"""
import pytest

from test_mpi_fluid import json_on_ranks

TOL = 1e-14


@pytest.mark.parametrize("ranks", [1, 2, 3])
def test_slabs_interpolate_and_spread_as_one_process(ranks, tmp_path):
    result = json_on_ranks(ranks, "coupling_ranks.py", tmp_path / "coupling.json")
    assert result["ranks"] == ranks
    for rank, r in enumerate(result["per_rank"]):
        bits = [k for k, v in r.items() if k.endswith("_bits")]
        assert len(bits) >= 4 and all(r[k] for k in bits), f"rank {rank}: {r}"
        diffs = [k for k in r if k.endswith("_diff")]
        assert len(diffs) >= 8 and all(r[k] <= TOL for k in diffs), f"rank {rank}: {r}"
    if ranks > 1:  # some particles were held off their slab, beyond its first ghost plane
        assert sum(r["held_outside"] for r in result["per_rank"]) > 0
        assert max(max(r["held_planes_out"]) for r in result["per_rank"]) > 1.0
