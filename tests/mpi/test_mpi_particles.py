"""The collision sub-steps shared out among 2 MPI ranks by contact cluster
(turbagg.backends.mpi_particles), against the serial split step in the same processes.

The cases are the Newton's-cradle triples of tests/unit/test_coupling_handover.py, two particle
steps each (tests/mpi/particles_ranks.py): A hits B, which is pushed into the free C; C joins
the sub-steps in flight on the rank that advances its cradle.
- ``clusters``: eight cradles, four to each rank; nothing to redo.
- ``rebuilds``: the same with a small skin, so the neighbour list is rebuilt inside the
  sub-steps: the ranks redo both steps the serial way.
- ``shared``: one C between two cradles, one on each rank, both pushing it: it would join on
  both ranks, so the step is redone.
Measure: the particle states, contact history, pair results and contact forces are the same
bits as the serial step's, on both ranks (the split changes which process computes a pair, not
its arithmetic), and the same particles join.
"""
import json

import pytest

from test_mpi_fluid import run_on_ranks


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("particles") / "result.json"
    run_on_ranks(2, "particles_ranks.py", out)
    return json.loads(out.read_text())


@pytest.mark.parametrize("case, per_rank, redone", [("clusters", [8, 8], 0), ("rebuilds", [8, 8], 2),
                                                    ("shared", [2, 2], 1)])
def test_the_ranks_advance_their_clusters_as_one_process(result, case, per_rank, redone):
    r = result[case]
    assert r["advanced_per_rank"] == per_rank
    assert r["redone"] == redone
    assert r["same_on_ranks"] and r["same_as_serial"]
    assert r["added_ranks"] == r["added_serial"] > 0
