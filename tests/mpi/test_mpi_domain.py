"""The particles' spatial decomposition (turbagg.backends.mpi_domain) on 2 and 3 MPI ranks:
tests/mpi/domain_ranks.py checks, on every rank, a migration and a ghost exchange of a known
particle set against the set itself.

Measure: exact. Migration and ghost copies move rows and never compute them, so every row must
arrive with its bits (positions, velocities, image counts, flags, contact history); the sets
must be exactly the slab's particles, the pairs with a particle in the slab, and the other
ranks' particles within the halo. With a halo below the pairs' reach the completeness check
fails (seen with 0.02 against 0.25), so it is not vacuous. Three ranks exercise a slab with two
different neighbours.
"""
import pytest

from test_mpi_fluid import json_on_ranks


@pytest.mark.parametrize("ranks", [2, 3])
def test_migration_and_ghosts_move_rows_exactly(ranks, tmp_path):
    result = json_on_ranks(ranks, "domain_ranks.py", tmp_path / "domain.json")
    assert result["ranks"] == ranks
    for rank, r in enumerate(result["per_rank"]):
        failed = [name for name, ok in r["checks"].items() if not ok]
        assert not failed, f"rank {rank}: {failed} ({r['counts']})"
        # the set reaches across the rank boundaries, so the checks are about something
        assert r["counts"]["ghosts"] > 0 and r["counts"]["pairs_with_a_ghost"] > 0
    assert sum(r["counts"]["owned"] for r in result["per_rank"]) == 600
