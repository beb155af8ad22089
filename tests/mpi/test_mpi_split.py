"""The particle step of the multiple-time-step loop on the distributed DEM (the particles
decomposed in space; turbagg.backends.mpi_dem.DistributedDEM.cover_flight, substep_mask and
advance_split) on 2 and 3 MPI ranks against the serial step: tests/mpi/split_ranks.py.

Measure: bit for bit. The look-ahead check's decision, the selection of the sub-stepped set,
and after every particle step the whole state, the contact history, the grown set and the
counts of joins and rebuilds, must be the serial ones exactly: each owned particle sees its
serial pairs from the same bits, and sums them in the serial order.

Checked as not vacuous (2 ranks): the run has sub-stepped clusters bonded across the rank
boundaries, free particles joining next to a member of another rank, rebuilds inside the
sub-steps and between the steps; the cradle's chain of joins, once without the look-ahead check
and once with it (widening the skin), and once at rest (no particle sub-stepped). In the cradle (without the look-ahead) a particle joins on its rank only through one that
joined on another: with the ranks' own findings used in place of the owners' (no exchange),
the cradle differs from the serial step; without the refresh of the ghosts before the selection the selection
differs from the eighth particle step on; with the ghosts' halo held at the first skin when the
look-ahead widens it, the cradle with the look-ahead differs.
"""
import pytest

from test_mpi_fluid import json_on_ranks


@pytest.mark.parametrize("ranks", [2, 3])
def test_split_step_on_ranks_is_the_serial_step(ranks, tmp_path):
    result = json_on_ranks(ranks, "split_ranks.py", tmp_path / "split.json")
    assert result["ranks"] == ranks
    steps = result["steps"]
    bad = [k for k, s in enumerate(steps) if not (s["same_selection"] and s["same"])]
    assert not bad, f"particle steps {bad} differ from the serial ones: {steps[bad[0]]}"
    # the decomposition and the hand-over were exercised
    assert min(s["substepped"] for s in steps) > 0
    assert max(s["bonded_across"] for s in steps) > 0
    assert sum(s["joined_across"] for s in steps) > 0
    assert sum(s["rebuilds"] for s in steps) > 0 and sum(s["covered"][0] for s in steps) > 0
    # the chain of joins across the boundary, without and with the look-ahead (a widened skin)
    cradle, covered, at_rest = result["cradle"], result["cradle_covered"], result["cradle_at_rest"]
    assert cradle["substepped_and_joined"][0] == [2, 2] and cradle["j_absent_from_l_rank"][0]
    assert covered["substepped_and_joined"][0] == [2, 2] and covered["skin_widened"]
    assert all(n == [0, 0] for n in at_rest["substepped_and_joined"])  # the free flight alone
    assert cradle["same"] and covered["same"] and at_rest["same"]
