#!/usr/bin/env python
"""What the VPLs miss behind glass: aic_cl's all-VPL reference against Mitsuba 3's path
tracer on the bundled Cornell box with a glass (or mirror) sphere standing on the floor.

Mitsuba carries the light that reaches the floor through the sphere (caustics) and the
light seen through it; aic_cl follows camera rays through the sphere (aic_cl.specular)
but its VPLs end at glass and its shadow rays are blocked by it.  Printed per region, the
mean radiance per channel aic_cl / Mitsuba: the pixels whose camera ray hits the sphere,
the floor around it (within 2.5 radii of its centre), and the whole image; pixels that see
the light, directly or along aic_cl's specular chain (dilated by one pixel), are left out.  Mitsuba uses a box pixel filter; aic_cl samples pixel
centres (the sphere's silhouette pixels differ by anti-aliasing only).

    python scripts/bench/bench_caustics.py --res 64 --spp 1024 --vpls 4096 --max-depth 6
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
from compare_mitsuba import default_scene_path, setup_mitsuba  # noqa: E402

CENTRE, RADIUS = np.array([-0.4, 0.3, 0.5]), 0.3
SPHERE = {"glass": '<bsdf type="dielectric"><float name="int_ior" value="1.5"/></bsdf>',
          "mirror": '<bsdf type="conductor"><string name="material" value="none"/></bsdf>'}


def scene_text(kind: str, res: int, max_depth: int) -> str:
    with open(default_scene_path(), encoding="utf-8") as fh:
        xml = fh.read()
    shape = (f'<shape type="sphere"><point name="center" x="{CENTRE[0]}" y="{CENTRE[1]}" z="{CENTRE[2]}"/>'
             f'<float name="radius" value="{RADIUS}"/>{SPHERE[kind]}</shape>\n</scene>')
    xml = xml.replace("</scene>", shape)
    xml = re.sub(r'<rfilter type="tent"/>', '<rfilter type="box"/>', xml)
    for name, value in (("resx", res), ("resy", res), ("max_depth", max_depth)):
        xml = re.sub(rf'<default name="{name}" value="[^"]*"/>', f'<default name="{name}" value="{value}"/>', xml)
    return xml


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--res", type=int, default=64)
    ap.add_argument("--spp", type=int, default=1024)
    ap.add_argument("--vpls", type=int, default=4096)
    ap.add_argument("--max-depth", type=int, default=6)
    ap.add_argument("--kinds", default="glass,mirror")
    ap.add_argument("--save", default=None, help="folder for both renders as EXR (optional)")
    args = ap.parse_args(argv)

    import aic_cl
    from aic_cl.frame import prepare_frame
    from aic_cl.settings import RenderSettings

    mi, variant = setup_mitsuba()
    print(f"Cornell box + sphere, {args.res}^2, max_depth {args.max_depth}, aic_cl reference {args.vpls} VPLs, "
          f"Mitsuba {variant} {args.spp} spp")
    print("| sphere | region | pixels | aic_cl / Mitsuba (R, G, B) |")
    print("|---|---|---|---|")
    for kind in args.kinds.split(","):
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "scene.xml")
            for name in os.listdir(os.path.dirname(default_scene_path())):
                if name != "scene.xml":
                    os.symlink(os.path.join(os.path.dirname(default_scene_path()), name), os.path.join(tmp, name))
            with open(path, "w") as fh:
                fh.write(scene_text(kind, args.res, args.max_depth))
            ms = mi.load_file(path)
            ref = np.array(mi.render(ms, spp=args.spp), np.float64)[..., :3]
            light = np.array(mi.render(mi.load_file(path, max_depth=1), spp=16), np.float64)[..., :3].max(axis=2) > 0
            scene = aic_cl.load_scene(path)
            ours = aic_cl.render(scene, method="reference", vpls=args.vpls, quiet=True).image.astype(np.float64)
            frame = prepare_frame(scene, RenderSettings(vpls=8, quiet=True))
            try:
                from aic_cl.surface import camera_rays
                o, d, _ = camera_rays(frame.scene)
                h = frame.tracer.intersect(o, d)
                p = o + d * h.t[:, None]
                # the light seen along a specular chain (its tiny reflections: anti-aliasing only)
                light |= (frame.emitted.max(axis=1) > 0).reshape(light.shape)
            finally:
                frame.close()
        if args.save:
            os.makedirs(args.save, exist_ok=True)
            aic_cl.write_image(os.path.join(args.save, f"{kind}_aic.exr"), ours.astype(np.float32))
            aic_cl.write_image(os.path.join(args.save, f"{kind}_mitsuba.exr"), ref.astype(np.float32))
        seen = np.zeros(light.shape, bool)
        seen[:] = light
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                seen |= np.roll(np.roll(light, dy, 0), dx, 1)
        keep = ~seen.ravel()
        on_sphere = h.hit & (np.linalg.norm(p - CENTRE, axis=1) < RADIUS * 1.001)
        near = h.hit & ~on_sphere & (np.abs(p[:, 1]) < 1e-3) & (np.linalg.norm((p - CENTRE)[:, [0, 2]], axis=1)
                                                                 < 2.5 * RADIUS)
        for label, sel in (("seen through / in the sphere", on_sphere), ("floor around the sphere", near),
                           ("whole image", np.ones_like(keep))):
            sel = sel & keep
            a = ours.reshape(-1, 3)[sel].mean(axis=0)
            b = ref.reshape(-1, 3)[sel].mean(axis=0)
            print(f"| {kind} | {label} | {int(sel.sum())} | {', '.join(f'{x:.3f}' for x in a / b)} |")


def test_smoke(capsys):
    import pytest
    pytest.importorskip("mitsuba")
    from _bench import smoke
    smoke(main, ["--res", "16", "--spp", "16", "--vpls", "64", "--max-depth", "3", "--kinds", "glass"], capsys,
          "| glass | seen through / in the sphere |", "| glass | whole image |")


if __name__ == "__main__":
    main()
