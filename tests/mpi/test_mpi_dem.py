"""A run of particles alone with the particles decomposed in space (turbagg.backends.mpi_dem),
on 2 and 3 MPI ranks, against the serial DEMSystem in the same processes
(tests/mpi/dem_ranks.py).

Measure: bit for bit. Each owned particle sums the same pair results in the same order as in
one process, and every pair is computed from the same bits, so the whole state (x, v, Ω, image
counts) and the history (keys and rows) gathered from the ranks must equal the serial ones
after every call, and the counts (bonded pairs, contacts) and the bonded pairs themselves too.
The energies and momenta are sums over the ranks, so they agree to round-off of the sum order
(1e-12 relative, 1e-14 of the momentum scale Σ m|v|). Checked as not vacuous: without the ghost
refresh before each pair evaluation the states differ from the fourth call on; with the halo cut
to 0.3 of the cutoff a bonded pair leaves a rank's list and the run stops.
"""
import numpy as np
import pytest

from test_mpi_fluid import json_on_ranks


@pytest.mark.parametrize("ranks", [2, 3])
def test_the_ranks_advance_the_particles_as_one_process(ranks, tmp_path):
    r = json_on_ranks(ranks, "dem_ranks.py", tmp_path / "dem.json")
    assert r["ranks"] == ranks
    for k, call in enumerate(r["calls"]):
        assert call["same"] and call["same_counts"] and call["same_bonded_pairs"], f"call {k}: {call}"
        ranks_e, serial_e = call["energy"]
        assert ranks_e == pytest.approx(serial_e, rel=1e-12)
        np.testing.assert_allclose(*call["momentum"], rtol=0, atol=1e-14 * 512 * 4.0)
    # the decomposition was exercised: particles changed rank, pairs bonded across a rank
    # boundary, the ranks rebuilt together as often as the serial list, and held ghosts
    assert r["changed_rank"] > 10
    assert max(c["bonded_across"] for c in r["calls"]) > 0 and r["calls"][-1]["n_bonded"] > 20
    assert r["rebuilds"] == [r["serial_rebuilds"]] * ranks and r["serial_rebuilds"] > 10
    assert min(r["ghosts"]) > 0
    # the sheet: from rank 0 alone through the box face to the last rank, the others empty
    e = r["empty_ranks"]
    assert e["same"]
    assert e["owned_at_start"] == [16] + [0] * (ranks - 1) and e["owned_at_end"][-1] > 0 and sum(e["owned_at_end"]) == 16
