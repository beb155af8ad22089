"""A run on MPI ranks holds the whole particle set on the root rank alone (issue: distributed
runs with MPI): the root makes the initial particles or reads a checkpoint's and sends each
rank the particles of its slab, and the outputs gather them there. tests/mpi/root_ranks.py runs
a small coupled run (216 particles), resumes it, and runs particles alone (1,728), on 2 ranks.

Measures, on the other rank, in each of the three runs: no neighbour list and no particle state
of the whole set, the initial particles never made, and no particle array of the checkpoint
received; its ``Simulation.particles()`` and ``agglomerates()`` are None. On the root: both
are the whole set's (the count of agglomerates that of the timeseries' last row), and every
snapshot of ``run.h5`` holds every particle. (That the runs are
the serial ones is tests/mpi/test_mpi_coupled.py and test_mpi_run.py.)
"""
from test_mpi_fluid import json_on_ranks


def test_only_the_root_holds_the_whole_particle_set(tmp_path):
    result = json_on_ranks(2, "root_ranks.py", tmp_path / "root.json")
    root, other = result["ranks"]
    n = root["coupled"]["n"]
    assert n == 216 and root["alone"]["n"] == 1728
    for run in ("coupled", "resumed", "alone"):
        assert root[run]["state"] == root[run]["n"], (run, root[run])
        assert 0 < other[run]["list"] < other[run]["n"], (run, other[run])
        assert 0 < other[run]["state"] < other[run]["n"], (run, other[run])
        assert other[run]["made_initial"] == 0, (run, other[run])
    assert root["coupled"]["made_initial"] == root["alone"]["made_initial"] == 1
    assert root["resumed"]["restored_arrays"] == [True] and other["resumed"]["restored_arrays"] == [False]
    assert root["coupled"]["particles"] == n
    assert root["coupled"]["agglomerates"] == result["n_agglomerates_at_end"]  # the timeseries' last row
    assert other["coupled"]["particles"] is None and other["coupled"]["agglomerates"] is None
    assert result["snapshot_rows"] and set(result["snapshot_rows"]) == {n}
