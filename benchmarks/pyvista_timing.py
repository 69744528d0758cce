"""pyvista's GPU volume mapper, timed at the same window and sample step as vdtf.

Shared by ``vh_error_vs_time.py`` and ``vtk_speed.py``. :func:`pyvista_time` runs this file in a
separate process (so VTK's OpenGL context and vdtf's stay apart, and a crash in VTK cannot take
the benchmark with it); run as a script it prints ``{"seconds": <median>}`` for the JSON
arguments ``dataset, tf, r, slices, repeats`` and optional ``toy`` (every 8th voxel),
``readback`` (count the screenshot as part of each frame), ``view`` (azimuth, elevation) and
``save`` (a path for the last frame's screenshot, ``.npy``).
"""

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path


def pyvista_time(dataset, tf, r, slices, repeats, *, toy=False, readback=False, timeout=900,
                 view=(30, 20), save=None):
    """Median seconds per frame of pyvista's GPU mapper on ``dataset`` (``"tooth"`` built in,
    else a shared data set) under ``tf`` at ``r``² pixels and the sample step of ``slices``,
    seen from ``view`` (azimuth, elevation of ``vdtf.Camera.orbit``); with ``save`` (a path)
    the last frame's screenshot is saved there as a ``.npy`` (uint8 RGBA)."""
    arg = json.dumps(dict(dataset=dataset, tf=tf.to_json(), r=r, slices=slices,
                          repeats=repeats, toy=toy, readback=readback, view=list(view),
                          save=None if save is None else str(save)))
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), arg],
                         capture_output=True, text=True, timeout=timeout)
    if out.returncode != 0:
        raise RuntimeError(out.stderr.strip().splitlines()[-1] if out.stderr else "failed")
    return json.loads(out.stdout.strip().splitlines()[-1])["seconds"]


def _main(args):
    import pyvista as pv
    from bench_common import load_dataset

    import vdtf

    vol = load_dataset(args["dataset"], args.get("toy", False))
    tf = vdtf.TransferFunction.from_json(args["tf"])
    az, el = args.get("view", (30, 20))
    cam = vdtf.Camera.orbit(az, el, size=(args["r"], args["r"])).resolve(vol)
    plan = vdtf.sampling.plan_slices(vol, cam, args["slices"])
    pl = pv.Plotter(off_screen=True, window_size=(args["r"], args["r"]))
    actor = vdtf.interop.add_volume(pl, vol, tf, mapper="gpu")
    actor.mapper.SetAutoAdjustSampleDistances(False)
    actor.mapper.SetSampleDistance(float(plan.ds))
    pl.camera.position = tuple(cam.eye)
    pl.camera.focal_point = tuple(cam.target)
    pl.camera.up = tuple(cam.up)
    pl.camera.view_angle = cam.fov
    pl.render()
    img = pl.screenshot(transparent_background=True, return_img=True)
    if img[..., 3].max() == 0:
        raise RuntimeError("pyvista's GPU volume mapper drew nothing")
    times = []
    for _ in range(args["repeats"]):
        pl.camera.azimuth += 1e-3  # a changed camera makes VTK render again
        t = time.perf_counter()
        pl.render()
        if args.get("readback"):
            pl.screenshot(transparent_background=True, return_img=True)
        times.append(time.perf_counter() - t)
    if args.get("save"):  # the last frame, as the screenshot gives it (uint8 RGBA)
        import numpy as np

        np.save(args["save"], pl.screenshot(transparent_background=True, return_img=True))
    print(json.dumps({"seconds": statistics.median(times)}))


if __name__ == "__main__":
    _main(json.loads(sys.argv[1]))
