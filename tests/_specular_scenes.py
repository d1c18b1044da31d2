"""Small scenes with delta surfaces, masks and bump maps, built from arrays (tests of
aic_cl.specular, aic_cl.mask and the bump / normal maps)."""

import numpy as np

from aic_cl.scene import Camera, EnvironmentLight, Material, PointLight
from aic_cl.scene.surface_ops import DeltaBsdf

from _scenes import lookat, make_scene, occluded_scene, quad

#: aluminium's complex index in linear RGB
AL_ETA, AL_K = np.array([1.65746, 0.880369, 0.521229]), np.array([9.22387, 6.26952, 4.837])
WALL = Material("wall", reflectance=np.full(3, 0.6))


def box_outside(lo, hi):
    """Triangles (12, 3, 3) of the box [lo, hi] with their front sides outwards."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
    faces = []
    for axis in range(3):
        for s in (-1.0, 1.0):
            cc = c.copy()
            cc[axis] += s * h[axis]
            u = np.zeros(3)
            v = np.zeros(3)
            u[(axis + 1) % 3] = h[(axis + 1) % 3]
            v[(axis + 2) % 3] = h[(axis + 2) % 3]
            faces += quad(cc, u, v) if s > 0 else quad(cc, v, u)  # u x v along +axis
    return np.array(faces)


def mirror_scenes(res=16, material=None, floor_half=4.0, floor=WALL):
    """(mirror scene, direct scene): a diffuse floor z = 0 under a point light, seen by a camera
    at z = 3 looking up into a horizontal mirror at z = 4 (an aluminium conductor, black for
    light paths), and the same floor seen directly from the mirror image of that camera
    (z = 5, looking down).  The mirror image is the direct one flipped left to right, times
    the conductor's Fresnel at each pixel's incidence."""
    mirror = material or Material("mirror", reflectance=np.zeros(3), delta_bsdf=DeltaBsdf("conductor", eta_c=AL_ETA, k=AL_K))
    light = PointLight(position=(0.0, 0.0, 1.0), intensity=(2.0, 3.0, 4.0))
    wall = floor
    floor = quad((0, 0, 0), (floor_half, 0, 0), (0, floor_half, 0))
    up = Camera(lookat((0, 0, 3.0), (0, 0, 4), (0, 1, 0)), fov_x=60.0, width=res, height=res)
    m = make_scene(np.concatenate([floor, quad((0, 0, 4), (0, 40, 0), (40, 0, 0))]), [wall, mirror], [0, 0, 1, 1],
                   point_lights=[light], camera=up, max_depth=3)
    down = Camera(lookat((0, 0, 5.0), (0, 0, 0), (0, 1, 0)), fov_x=60.0, width=res, height=res)
    d = make_scene(floor, [wall], [0, 0], point_lights=[light], camera=down, max_depth=3)
    return m, d


def mirror_wall_scenes(res=16):
    """:func:`mirror_scenes` with a diffuse wall standing on the floor (x = 2, facing the light):
    bounce VPLs on the floor light the wall and those on the wall light the floor, so a
    depth-1 VPL carries light that a shading point seen in the mirror at max_depth 3 must not
    receive."""
    wall = quad((2.0, 0, 0.75), (0, 0, 0.75), (0, 4, 0))
    out = []
    for s in mirror_scenes(res=res):
        tris = np.concatenate([s.positions[s.triangles].astype(np.float64), wall])
        out.append(make_scene(tris, list(s.materials), np.concatenate([s.tri_material, [0, 0]]),
                              point_lights=s.point_lights, camera=s.camera, max_depth=s.max_depth))
    return tuple(out)


def pane_scene(kind="thindielectric", eta=1.5, thickness=0.0, res=8, sky=0.5, max_depth=-1):
    """A camera at z = 3 looking down at a diffuse floor z = 0 (point light at z = 1) through a
    glass pane at z = 2 that covers the view: a single quad (``thickness`` 0) or a slab of
    that thickness (top and bottom faces, front sides outwards); a constant sky above."""
    glass = Material("glass", reflectance=np.zeros(3), delta_bsdf=DeltaBsdf(kind, eta=eta))
    top = quad((0, 0, 2.0), (50, 0, 0), (0, 50, 0))
    tris = top if thickness == 0 else np.concatenate([top, quad((0, 0, 2.0 - thickness), (0, 50, 0), (50, 0, 0))])
    tris = np.concatenate([quad((0, 0, 0), (50, 0, 0), (0, 50, 0)), tris])
    cam = Camera(lookat((0, 0, 3.0), (0, 0, 0), (0, 1, 0)), fov_x=50.0, width=res, height=res)
    s = make_scene(tris, [WALL, glass], [0, 0] + [1] * (len(tris) - 2),
                   point_lights=[PointLight((0.0, 0.0, 1.0), (2.0, 2.0, 2.0))], camera=cam, max_depth=max_depth)
    return s.replace(environment=EnvironmentLight(radiance=np.full(3, sky)))


def glass_room(res=16, max_depth=-1, kind="dielectric", eta=1.5):
    """occluded_scene with a glass box standing on the floor in front of the camera: pixels
    on it have shading points through refraction and reflection (several per pixel)."""
    base = occluded_scene(res=res, max_depth=max_depth)
    glass = Material("glass", reflectance=np.zeros(3), delta_bsdf=DeltaBsdf(kind, eta=eta))
    box = box_outside((-0.2, -0.9, 0.0), (0.6, -0.3, 0.7))
    tris = np.concatenate([base.positions[base.triangles].astype(np.float64), box])
    mat = np.concatenate([base.tri_material, np.full(len(box), 2, np.int32)])
    em = np.concatenate([base.tri_emission, np.zeros((len(box), 3))])
    return make_scene(tris, list(base.materials) + [glass], mat, tri_emission=em, camera=base.camera,
                      max_depth=max_depth)


def camera_in_glass(res=16):
    """The camera inside a glass box in a lit room: rays beyond the critical angle are totally
    reflected inside the box."""
    base = occluded_scene(res=res, max_depth=-1)
    glass = Material("glass", reflectance=np.zeros(3), delta_bsdf=DeltaBsdf("dielectric", eta=1.5))
    o = base.camera.origin
    box = box_outside(o - 0.3, o + 0.3)
    tris = np.concatenate([base.positions[base.triangles].astype(np.float64), box])
    mat = np.concatenate([base.tri_material, np.full(len(box), 2, np.int32)])
    em = np.concatenate([base.tri_emission, np.zeros((len(box), 3))])
    return make_scene(tris, list(base.materials) + [glass], mat, tri_emission=em, camera=base.camera, max_depth=-1)
