"""Provenance stamped on every output file: package version, git hash, resolved config."""
from __future__ import annotations

import functools
import subprocess
from pathlib import Path

from turbagg import __version__

__all__ = ["version", "git_hash", "provenance_attrs"]


def version() -> str:
    """The installed turbagg version."""
    return __version__


@functools.lru_cache(maxsize=1)
def git_hash() -> str:
    """Commit of the source tree turbagg was imported from, with ``-dirty`` when it has
    uncommitted changes; ``unknown`` outside a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        if rev.returncode != 0:
            return "unknown"
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=here, capture_output=True, text=True,
            timeout=5,
        )
        return rev.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def provenance_attrs(config_toml: str) -> dict[str, str]:
    """Attributes every HDF5 output carries: ``config`` (resolved TOML), ``version``, ``git_hash``."""
    return {"config": config_toml, "version": version(), "git_hash": git_hash()}
