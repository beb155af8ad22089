"""A program that holds a run's output files open to read them (h5py here; ParaView, a notebook)
must not stop the run: the writers open the files without HDF5's file lock
(turbagg.io.h5.writable). With the lock, the write raised "Resource temporarily unavailable"
and the run stopped at its next output."""
import subprocess
import sys

import numpy as np

from turbagg.io.h5 import FieldWriter, RunWriter, read_timeseries

HOLD = ("import sys, time, h5py\n"
        "files = [h5py.File(p, 'r') for p in sys.argv[1:]]\n"
        "print('open', flush=True)\n"
        "time.sleep(120)\n")


def test_writes_go_on_while_another_program_reads_the_files(tmp_path):
    run_h5, fields_h5 = tmp_path / "run.h5", tmp_path / "fields.h5"
    writer, fields = RunWriter(run_h5, {"version": "test"}), FieldWriter(fields_h5, {"version": "test"})
    writer.append_timeseries({"t": 0.0, "q": 1.0})
    fields.write(0.0, np.zeros((3, 4, 4, 4)))
    reader = subprocess.Popen([sys.executable, "-c", HOLD, str(run_h5), str(fields_h5)], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert reader.stdout.readline().strip() == "open"
        writer.append_timeseries({"t": 0.1, "q": 2.0})
        writer.write_snapshot(0.1, {"x": np.ones((2, 3))})
        fields.write(0.1, np.ones((3, 4, 4, 4)))
    finally:
        reader.kill()
        reader.wait()
    ts = read_timeseries(run_h5)
    assert ts["t"].tolist() == [0.0, 0.1] and ts["q"].tolist() == [1.0, 2.0]
