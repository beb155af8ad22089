"""Open a run's ``run.xdmf`` in ParaView and dump what ParaView reads, for comparison with run.h5.

    xvfb-run -a pvpython tools/paraview_check.py RUN_DIR OUT_DIR

Runs under ParaView's own Python (``pvpython``, from the ``paraview`` and ``python3-paraview``
system packages; ``xvfb-run`` from ``xvfb`` gives it a display), which has numpy but not the
turbagg stack. For every time step of the file it fetches the ``particles`` block (positions and
every point array) and the ``fluid`` block (the velocity on the grid, with each node's
coordinates), and writes them to ``OUT_DIR/paraview.npz`` under ``<block>/<time index>/<name>``
(``times`` holds the times). It renders ``OUT_DIR/particles.png``: the particles alone (their own
block, extracted from the fluid grid they sit in) as spheres of their radius coloured by
agglomerate id, at the last time. ``tests/unit/test_paraview.py`` runs it and compares
every value with ``run.h5`` and ``fields.h5``.
"""
import sys
from pathlib import Path

import numpy as np
from paraview import servermanager
from paraview.simple import (
    ColorBy,
    ExtractBlock,
    GetActiveViewOrCreate,
    Glyph,
    Render,
    ResetCamera,
    SaveScreenshot,
    Show,
    XDMFReader,
)
from vtk.numpy_interface import dataset_adapter as dsa


def _blocks(data):
    """{block name: vtk data set} of the reader's multiblock output."""
    out = {}
    for i in range(data.GetNumberOfBlocks()):
        name = data.GetMetaData(i).Get(data.NAME()) if data.HasMetaData(i) else str(i)
        out[name] = data.GetBlock(i)
    return out


def main(run_dir: Path, out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    reader = XDMFReader(FileNames=[str(run_dir / "run.xdmf")])
    reader.UpdatePipelineInformation()
    times = list(reader.TimestepValues)
    dump = {"times": np.array(times)}
    for i, t in enumerate(times):
        reader.UpdatePipeline(t)
        for name, block in _blocks(servermanager.Fetch(reader)).items():
            if block is None:
                continue
            wrapped = dsa.WrapDataObject(block)
            n = block.GetNumberOfPoints()
            dump[f"{name}/{i}/points"] = np.array([block.GetPoint(p) for p in range(n)])
            for key in wrapped.PointData.keys():
                dump[f"{name}/{i}/{key}"] = np.array(wrapped.PointData[key])
    np.savez(out_dir / "paraview.npz", **dump)

    view = GetActiveViewOrCreate("RenderView")
    view.ViewSize = [900, 700]
    view.ViewTime = times[-1]
    particles = ExtractBlock(Input=reader)
    particles.Selectors = ["/Root/particles"]
    spheres = Glyph(Input=particles, GlyphType="Sphere")
    spheres.ScaleArray = ["POINTS", "radius"]
    spheres.ScaleFactor = 2.0  # the glyph's unit sphere has diameter 1
    spheres.GlyphMode = "All Points"
    display = Show(spheres, view)
    ColorBy(display, ("POINTS", "agglomerate_id"))
    display.RescaleTransferFunctionToDataRange(True, False)
    display.SetScalarBarVisibility(view, True)
    ResetCamera(view)
    view.GetActiveCamera().Azimuth(30)
    view.GetActiveCamera().Elevation(25)
    ResetCamera(view)
    Render(view)
    SaveScreenshot(str(out_dir / "particles.png"), view, ImageResolution=[900, 700])
    print(f"{len(times)} times; wrote {out_dir / 'paraview.npz'} and {out_dir / 'particles.png'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
