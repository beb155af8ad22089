"""turbagg: turbulent agglomeration of adhesive particles.

Pseudo-spectral DNS of forced isotropic turbulence, adhesive soft-sphere DEM (JKR with
rolling, sliding and twisting resistance), and one- or two-way point-force coupling, after
Dizaji & Marshall, "On the significance of two-way coupling in simulation of turbulent
particle agglomeration".
"""
import os as _os
from importlib.metadata import PackageNotFoundError, version as _version

# pyFFTW's OpenMP threads and numba's default (OpenMP/TBB) threading layer oversubscribe the
# cores when both run in one process (docs/performance.md). The workqueue layer does not clash. Only a default: a user's NUMBA_THREADING_LAYER wins.
_os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

try:
    __version__ = _version("turbagg")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__", "Simulation", "config_from", "load_config"]


def __getattr__(name):
    """The Python API, imported on first use (``import turbagg`` stays light):
    :class:`turbagg.run.Simulation`, :func:`turbagg.config.config_from`,
    :func:`turbagg.config.load_config`."""
    if name == "Simulation":
        from turbagg.run.simulation import Simulation

        return Simulation
    if name in ("config_from", "load_config"):
        from turbagg import config

        return getattr(config, name)
    raise AttributeError(f"module 'turbagg' has no attribute {name!r}")
