"""The local volume fraction phi on MPI ranks with the particles decomposed in space, as the
coupled stepper computes it (each rank over its owned and ghost particles, ghosts out to R_phi,
on the whole set's cell list), against phi of the whole set in one process:
tests/mpi/phi_ranks.py.

Measure: bit for bit. The sum of each phi runs over the cells around the particle in a fixed
order and over each cell's particles in index order; the local particles are in global-id
order and hold every particle within R_phi of an owned one, so on the whole set's cells it is
the serial sum term by term. Checked as not vacuous: every particle has neighbours in its ball,
and the ranks hold ghosts (the balls reach across the slab edges). On 2 ranks, with the
ghosts' halo at the neighbour list's cutoff alone (reach = 0) phi differs from the second call
on. The radii are equal here, so the order of the terms does not change the sum; that the
whole set's cell count gives the whole set's order is checked with unequal radii in
tests/unit/test_coupling_volume_fraction.py.
"""
import pytest

from test_mpi_fluid import json_on_ranks


@pytest.mark.parametrize("ranks", [2, 3])
def test_phi_on_ranks_is_the_serial_phi(ranks, tmp_path):
    result = json_on_ranks(ranks, "phi_ranks.py", tmp_path / "phi.json")
    assert result["ranks"] == ranks
    steps = result["steps"]
    assert all(s["crowded"] == 512 and s["ghosts"] > 0 for s in steps), steps
    bad = [k for k, s in enumerate(steps) if not s["same"]]
    assert not bad, f"phi on the ranks differs from the serial phi at calls {bad}"
