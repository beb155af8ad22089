"""The ghosted blocks the MPI coupling keeps between interpolations
(turbagg.backends.mpi_coupling._Blocks): a block is kept only for a buffer that store_pair
wrote, is dropped at the next write into that buffer, and goes with the buffer, so fields that
change are never read from a stale block. (Agreement with one process: tests/mpi.)"""
import gc

import numpy as np

from turbagg.backends.mpi_coupling import _Blocks


def test_a_block_lives_from_one_write_of_its_buffer_to_the_next():
    blocks = _Blocks()
    buf = np.zeros((4, 8, 8, 6))
    nm = buf[...]  # the interpolation sees a view of the buffer with its shape and strides
    blocks.put(nm, 3, np.ones(1))
    assert blocks.get(nm, 3) is None  # never written by store_pair: nothing kept
    blocks.written(buf)
    assert blocks.get(nm, 3) is None
    block = np.ones(1)
    blocks.put(nm, 3, block)
    assert blocks.get(nm, 3) is block and blocks.get(nm, 1) is None
    blocks.written(buf)  # the next fluid step's fields
    assert blocks.get(nm, 3) is None


def test_other_fields_and_freed_buffers_keep_nothing():
    blocks = _Blocks()
    buf = np.zeros((4, 8, 8, 6))
    blocks.written(buf)
    other = np.zeros((4, 8, 8, 12))  # e.g. the 12 gradient fields of a snapshot
    blocks.put(other, 3, np.ones(1))
    assert blocks.get(other, 3) is None
    blocks.put(buf, 3, np.ones(1))
    del buf
    gc.collect()
    assert blocks._kept == {}
