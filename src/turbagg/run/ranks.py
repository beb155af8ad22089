"""The processes one run spans: one, or the MPI ranks of a distributed backend
(:mod:`turbagg.backends.mpi`).

Every rank runs the same loop and takes part in every collective step (the gathers of the
outputs and checkpoints, the reductions of the diagnostics); only the root rank writes files
and draws the progress bar. What the ranks decide apart they decide together: a write that
fails on the root stops every rank with the root's message (:meth:`Ranks.agree`), and a stop
request (Ctrl-C, which the launcher passes to every rank) takes effect at the same step on all
of them (:meth:`Ranks.any`). A single process has none of this cost: every method returns its
argument.
"""
from __future__ import annotations

from turbagg.config import ConfigError

__all__ = ["Ranks"]


class Ranks:
    """The ranks of the communicator ``comm`` (None: one process)."""

    def __init__(self, comm=None):
        self.comm = comm
        self.size = 1 if comm is None else comm.Get_size()
        self.rank = 0 if comm is None else comm.Get_rank()

    @classmethod
    def launched(cls) -> "Ranks":
        """The ranks this process was started on (one process without mpiexec; BackendError
        where mpiexec started several and the MPI stack is missing)."""
        from turbagg.backends.mpi import world_size

        if world_size() == 1:
            return cls(None)
        from turbagg.backends import get_backend

        return cls(get_backend("mpi").comm)

    @property
    def root(self) -> bool:
        """Whether this process writes the run's files (rank 0)."""
        return self.rank == 0

    def agree(self, value):
        """The root's ``value`` on every rank."""
        return value if self.size == 1 else self.comm.bcast(value, root=0)

    def on_root(self, fn, errors=(ConfigError,)):
        """``fn()`` on the root rank alone: its value there, None on the others. An exception of
        a type in ``errors`` that it raises there is raised on every rank (the same type and
        message), so that no rank waits for one that stopped."""
        if self.size == 1:
            return fn()
        value, failed = None, None
        if self.root:
            try:
                value = fn()
            except errors as err:
                failed = (type(err), str(err))
        failed = self.agree(failed)
        if failed is not None:
            raise failed[0](failed[1])
        return value

    def any(self, flag: bool) -> bool:
        """Whether ``flag`` holds on any rank."""
        return bool(flag) if self.size == 1 else bool(self.comm.allreduce(bool(flag), op=_lor()))


def _lor():
    from mpi4py import MPI

    return MPI.LOR
