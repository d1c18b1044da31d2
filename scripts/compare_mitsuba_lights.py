#!/usr/bin/env python
"""Check aic_cl's spot, directional, constant and envmap emitters against Mitsuba 3.

One scene file (a floor and a cube above it, seen from above; ``SCENE`` below) lit by a sun
and a constant sky (``sky``), or by a tilted 16 x 32 envmap with a sun-like blob (``env``),
rendered by Mitsuba's path tracer (box filter) and by aic_cl's all-VPL reference; printed:
aic_cl / Mitsuba - 1 of the image mean per RGB channel, for each VPL seed, and the s.d.
over seeds (the VPL noise).  ``tests/test_mitsuba_lights.py`` (slow) imports this file.

    python scripts/compare_mitsuba_lights.py --res 32 --spp 1024 --seeds 4

(the defaults; a few minutes on two cores).  Mitsuba comes with the ``test`` extra (variant: ``aic_cl.groundtruth.setup_mitsuba``).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from aic_cl.groundtruth import setup_mitsuba  # noqa: F401 (re-exported for the tests)

#: case -> (scene, max_depth, aic_cl VPLs)
CASES = {"sky2": ("sky", 2, 8192), "sky3": ("sky", 3, 16384), "env2": ("env", 2, 8192)}

SCENE = """<scene version="3.0.0">
  <default name="res" value="32"/>
  <default name="max_depth" value="2"/>
  <default name="spp" value="64"/>
  <integrator type="path"><integer name="max_depth" value="$max_depth"/></integrator>
  <sensor type="perspective">
    <float name="fov" value="40"/>
    <transform name="to_world"><lookat origin="0, -0.5, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
    <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
    <film type="hdrfilm"><integer name="width" value="$res"/><integer name="height" value="$res"/>
      <rfilter type="box"/></film>
  </sensor>
  <bsdf type="diffuse" id="grey"><rgb name="reflectance" value="0.6, 0.5, 0.4"/></bsdf>
  <shape type="rectangle"><transform name="to_world"><scale value="3"/></transform><ref id="grey"/></shape>
  <shape type="cube"><transform name="to_world"><scale value="0.3"/><translate x="-2" y="0" z="1.2"/></transform>
    <ref id="grey"/></shape>
  LIGHTS
</scene>
"""
SKY = """<emitter type="directional"><vector name="direction" x="0.5" y="0.3" z="-1"/>
    <rgb name="irradiance" value="2, 2, 1.5"/></emitter>
  <emitter type="constant"><rgb name="radiance" value="0.2, 0.3, 0.5"/></emitter>"""
ENV = """<emitter type="envmap"><string name="filename" value="sky.exr"/>
    <transform name="to_world"><rotate x="1" angle="50"/><rotate z="1" angle="30"/></transform></emitter>"""



def sky_map(path):
    """A 16 x 32 gradient sky with a sun-like blob of 2 x 2 texels."""
    import OpenImageIO as oiio
    h, w = 16, 32
    t = (np.arange(h) / (h - 1))[:, None, None]
    img = np.broadcast_to(np.array([0.2, 0.3, 0.6]) * (1.2 - t) + 0.05, (h, w, 3)).copy()
    img[3:5, 10:12] = (30, 25, 18)
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(w, h, 3, oiio.FLOAT))
    out.write_image(img.astype(np.float32))
    out.close()


def write_files(folder) -> dict:
    """The two scene files and the envmap in ``folder``: ``{"sky": path, "env": path}``."""
    folder = str(folder)
    sky_map(os.path.join(folder, "sky.exr"))
    out = {}
    for name, lights in (("sky", SKY), ("env", ENV)):
        out[name] = os.path.join(folder, name + ".xml")
        with open(out[name], "w", encoding="utf-8") as f:
            f.write(SCENE.replace("LIGHTS", lights))
    return out


def mitsuba_means(files: dict, res: int, spp: int, seed: int = 1) -> dict:
    """Mitsuba's image mean (3,) per case."""
    mi, _ = setup_mitsuba()
    out = {}
    for case, (name, depth, _) in CASES.items():
        scene = mi.load_file(files[name], max_depth=depth, spp=spp, res=res)
        out[case] = np.asarray(mi.render(scene, seed=seed), np.float64)[..., :3].mean(axis=(0, 1))
    return out


def aic_mean(scene, vpls: int, vpl_seed: int = 0) -> np.ndarray:
    """aic_cl's reference image mean (3,) of a loaded scene."""
    import aic_cl
    return aic_cl.render(scene, vpls=vpls, vpl_seed=vpl_seed).image.astype(np.float64).mean(axis=(0, 1))


def main(argv=None) -> int:
    import tempfile

    import aic_cl
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=32)
    ap.add_argument("--spp", type=int, default=1024)
    ap.add_argument("--seeds", type=int, default=4)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        files = write_files(d)
        mit = mitsuba_means(files, a.res, a.spp)
        for case, (name, depth, vpls) in CASES.items():
            scene = aic_cl.load_scene(files[name], max_depth=depth, res=a.res)
            diffs = np.array([aic_mean(scene, vpls, s) / mit[case] - 1 for s in range(a.seeds)])
            for s, dd in enumerate(diffs):
                print(f"{case}  vpl_seed {s}  " + " ".join(f"{100 * x:+.2f}%" for x in dd))
            print(f"{case}  s.d. over seeds " + " ".join(f"{100 * x:.2f}%" for x in diffs.std(axis=0, ddof=1)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
