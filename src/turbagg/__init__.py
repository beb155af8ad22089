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

__all__ = ["__version__", "Simulation", "config_from", "load_config", "analyze_run", "analyze_file", "load_run",
           "plot_all", "run_study", "STUDIES"]

#: Where each name of the Python API lives (imported on first use: ``import turbagg`` stays light).
_API = {
    "Simulation": "turbagg.run.simulation",
    "config_from": "turbagg.config",
    "load_config": "turbagg.config",
    "analyze_run": "turbagg.run.postprocess",
    "analyze_file": "turbagg.run.postprocess",
    "load_run": "turbagg.plots",
    "plot_all": "turbagg.plots",
    "run_study": "turbagg.run.study",
    "STUDIES": "turbagg.run.study",
}


def __getattr__(name):
    """The Python API (docs/api.md): the names of :data:`_API`, imported on first use."""
    if name in _API:
        from importlib import import_module

        return getattr(import_module(_API[name]), name)
    raise AttributeError(f"module 'turbagg' has no attribute {name!r}")
