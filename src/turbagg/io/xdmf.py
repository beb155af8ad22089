"""XDMF sidecar so ParaView (or VisIt) opens a run: ``run.xdmf`` beside ``run.h5``.

XDMF is an XML description of heavy data kept in HDF5; nothing is copied. The file holds two
temporal collections:

* ``particles``: one Polyvertex grid per snapshot of ``run.h5`` (``snapshots/<index>``) with
  geometry ``x`` and every per-particle dataset of the snapshot as a Scalar (N) or Vector (N×3)
  attribute (v, omega, radius, u_fluid, vorticity_fluid, strain_rate, slip, agglomerate_id);
* ``fluid``: one 3DCoRectMesh per field snapshot of ``fields.h5`` (``fields/<index>/u``, the
  velocity on the N³ nodes as (N, N, N, 3) float32, written every ``output.field_interval``),
  origin 0 and spacing 2π/N. XDMF reads the slowest axis as z and the fastest as x, so ``u`` is
  stored as ``u[k, j, i]`` for the node (x, y, z) = (i, j, k)·Δx (:class:`turbagg.io.h5.FieldWriter`).

The sidecar is rewritten from the HDF5 contents after every snapshot, so it always matches them.
"""
from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import h5py
import numpy as np

from turbagg.fluid.grid import BOX_LENGTH
from turbagg.io.checkpoint import write_text_atomic

__all__ = ["write_xdmf"]

_NUMBER = {"f": "Float", "i": "Int", "u": "UInt"}


def _item(fname: str, path: str, shape: tuple[int, ...], dtype: np.dtype) -> str:
    kind = _NUMBER.get(dtype.kind, "Float")
    dims = " ".join(str(s) for s in shape)
    return (f'<DataItem Dimensions="{dims}" NumberType="{kind}" Precision="{dtype.itemsize}" Format="HDF">'
            f"{fname}:{path}</DataItem>")


def _particle_grids(run_h5: Path) -> list[str]:
    out = []
    with h5py.File(run_h5, "r") as f:
        if "snapshots" not in f:
            return out
        for name, g in f["snapshots"].items():
            x = g["x"]
            n = x.shape[0]
            parts = [f'<Grid Name="particles {name}" GridType="Uniform">',
                     f'<Time Value="{float(g.attrs["t"])!r}"/>',
                     f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}"/>',
                     '<Geometry GeometryType="XYZ">' + _item(run_h5.name, f"/snapshots/{name}/x", x.shape, x.dtype)
                     + "</Geometry>"]
            for key, ds in g.items():
                if key == "x" or ds.shape[:1] != (n,) or ds.ndim > 2:
                    continue
                kind = "Vector" if ds.ndim == 2 and ds.shape[1] == 3 else "Scalar" if ds.ndim == 1 else None
                if kind is None:
                    continue
                parts.append(f'<Attribute Name={quoteattr(key)} AttributeType="{kind}" Center="Node">'
                             + _item(run_h5.name, f"/snapshots/{name}/{key}", ds.shape, ds.dtype) + "</Attribute>")
            parts.append("</Grid>")
            out.append("\n".join(parts))
    return out


def _fluid_grids(fields_h5: Path) -> list[str]:
    out = []
    if not fields_h5.is_file():
        return out
    with h5py.File(fields_h5, "r") as f:
        if "fields" not in f:
            return out
        for name, g in f["fields"].items():
            u = g["u"]
            n = u.shape[0]
            dx = BOX_LENGTH / n
            out.append("\n".join([
                f'<Grid Name="fluid {name}" GridType="Uniform">',
                f'<Time Value="{float(g.attrs["t"])!r}"/>',
                f'<Topology TopologyType="3DCoRectMesh" Dimensions="{n} {n} {n}"/>',
                '<Geometry GeometryType="ORIGIN_DXDYDZ">',
                '<DataItem Dimensions="3" NumberType="Float" Precision="8" Format="XML">0 0 0</DataItem>',
                f'<DataItem Dimensions="3" NumberType="Float" Precision="8" Format="XML">{dx!r} {dx!r} {dx!r}</DataItem>',
                "</Geometry>",
                '<Attribute Name="u" AttributeType="Vector" Center="Node">'
                + _item(fields_h5.name, f"/fields/{name}/u", u.shape, u.dtype) + "</Attribute>",
                "</Grid>",
            ]))
    return out


def write_xdmf(run_dir: str | Path) -> Path:
    """(Re)write ``run_dir/run.xdmf`` describing the particle snapshots of ``run.h5`` and the
    fluid fields of ``fields.h5`` (atomically: temporary file, then rename; when the write
    fails the temporary file is removed and the previous ``run.xdmf`` stays as it was)."""
    run_dir = Path(run_dir)
    blocks = []
    for title, grids in (("particles", _particle_grids(run_dir / "run.h5")),
                         ("fluid", _fluid_grids(run_dir / "fields.h5"))):
        if grids:
            blocks.append(f'<Grid Name="{title}" GridType="Collection" CollectionType="Temporal">\n'
                          + "\n".join(grids) + "\n</Grid>")
    text = ('<?xml version="1.0" ?>\n<Xdmf Version="3.0">\n<Domain>\n' + "\n".join(blocks)
            + "\n</Domain>\n</Xdmf>\n")
    path = run_dir / "run.xdmf"
    write_text_atomic(path, text)
    return path
