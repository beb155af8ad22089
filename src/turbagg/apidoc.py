"""The API reference (``docs/api.md``), generated from the docstrings of the public names.

    python -m turbagg.apidoc > docs/api.md

Covers the names of ``turbagg.__all__`` (the methods of :class:`~turbagg.run.simulation.Simulation`
among them) and the public names of :mod:`turbagg.analysis`. A test checks that the committed file
is what this module writes, so the reference cannot drift from the code.
"""
from __future__ import annotations

import dataclasses
import inspect
import re
import sys

__all__ = ["render"]

#: Modules whose ``__all__`` the reference lists, with a heading each.
SECTIONS = (
    ("turbagg", "Runs, studies, analysis and figures"),
    ("turbagg.analysis", "Agglomerate measures and ensemble statistics (`turbagg.analysis`)"),
)


def _doc(obj) -> str:
    return inspect.cleandoc(obj.__doc__ or "(no docstring)")


_NUMPY_SCALAR = re.compile(r"np\.(?:float|int)\d+\(([^()]*)\)")


def _plain(text: str) -> str:
    """Numpy scalars written as plain numbers (``np.float64(0.5)`` → ``0.5``, NumPy ≥ 2's repr,
    so that the reference reads the same under every NumPy the package supports)."""
    return _NUMPY_SCALAR.sub(r"\1", text)


def _signature(name: str, obj) -> str:
    try:
        return _plain(f"{name}{inspect.signature(obj)}")
    except (TypeError, ValueError):
        return name


def _entry(qualname: str, obj, level: int = 3) -> list[str]:
    head = "#" * level
    if inspect.isclass(obj) and not dataclasses.is_dataclass(obj):  # built by its class methods
        lines = [f"{head} class `{qualname}`", "", _doc(obj), ""]
    elif inspect.isclass(obj) or inspect.isfunction(obj) or inspect.ismethod(obj):
        lines = [f"{head} `{_signature(qualname, obj)}`", "", _doc(obj), ""]
    else:
        lines = [f"{head} `{qualname}`", "", f"A {type(obj).__name__}: {', '.join(map(str, obj))}."
                 if isinstance(obj, dict) else _plain(repr(obj)), ""]
    if inspect.isclass(obj):
        for name, member in obj.__dict__.items():
            if name.startswith("_"):
                continue
            if isinstance(member, (classmethod, staticmethod)):
                member = member.__func__
            if isinstance(member, property):
                lines += [f"{head}# `{qualname}.{name}` (property)", "", _doc(member), ""]
            elif inspect.isfunction(member):
                lines += _entry(f"{qualname}.{name}", member, level + 1)
    return lines


def render() -> str:
    """The Markdown of docs/api.md."""
    from importlib import import_module

    out = ["# Python API reference", "",
           "Generated from the docstrings by `python -m turbagg.apidoc > docs/api.md`; do not edit by hand.",
           "Every name below is importable from the module of its section "
           "(`turbagg.Simulation`, `turbagg.analysis.estimate`, …).", ""]
    for module, title in SECTIONS:
        mod = import_module(module)
        out += [f"## {title}", ""]
        for name in mod.__all__:
            if name.startswith("__"):
                continue
            out += _entry(f"{module}.{name}", getattr(mod, name))
    return "\n".join(out).rstrip() + "\n"


if __name__ == "__main__":
    sys.stdout.write(render())
