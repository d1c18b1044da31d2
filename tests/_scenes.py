"""Small analytic scenes built directly from arrays (no scene file), for tests with known answers."""

import contextlib

import numpy as np

from aic_cl.scene import Camera, Material, PointLight, Scene  # noqa: F401 (re-exported for tests)


def lookat(origin, target, up):
    """Mitsuba's look_at: camera-to-world with columns left, up, dir, origin."""
    origin, target, up = (np.asarray(a, np.float64) for a in (origin, target, up))
    d = target - origin
    d /= np.linalg.norm(d)
    left = np.cross(up, d)
    left /= np.linalg.norm(left)
    new_up = np.cross(d, left)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = left, new_up, d, origin
    return m


def make_scene(tris, materials, tri_material, tri_emission=None, point_lights=(), camera=None, max_depth=-1,
               name="test"):
    """A Scene from a triangle soup ``tris`` (T, 3, 3); flat normals, no uvs."""
    tris = np.asarray(tris, np.float64)
    t = tris.shape[0]
    pos = tris.reshape(-1, 3).astype(np.float32)
    ng = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    ng /= np.maximum(np.linalg.norm(ng, axis=1, keepdims=True), 1e-30)
    nrm = np.repeat(ng, 3, axis=0).astype(np.float32)
    em = np.zeros((t, 3), np.float32) if tri_emission is None else np.asarray(tri_emission, np.float32)
    return Scene(positions=pos, normals=nrm, uvs=np.zeros((3 * t, 2), np.float32),
                 triangles=np.arange(3 * t, dtype=np.int32).reshape(t, 3),
                 tri_material=np.asarray(tri_material, np.int32), tri_emission=em, materials=tuple(materials),
                 point_lights=tuple(point_lights), camera=camera, max_depth=max_depth, name=name)


def quad(center, u, v):
    """Two triangles of the parallelogram center +- u +- v, front side along u x v."""
    c, u, v = (np.asarray(a, np.float64) for a in (center, u, v))
    p = [c - u - v, c + u - v, c + u + v, c - u + v]
    return [[p[0], p[1], p[2]], [p[0], p[2], p[3]]]


def plane_with_point_light(albedo=0.6, height=1.0, intensity=(2.0, 3.0, 4.0), res=32, half=2.0):
    """A diffuse square z = 0 of half-size ``half``, a point light at (0, 0, height),
    and a camera at (0, 0, 3) looking straight down at it."""
    mat = Material("plane", reflectance=np.full(3, albedo))
    cam = Camera(lookat((0, 0, 3.0), (0, 0, 0), (0, 1, 0)), fov_x=60.0, width=res, height=res)
    light = PointLight(position=(0.0, 0.0, height), intensity=intensity)
    return make_scene(quad((0, 0, 0), (half, 0, 0), (0, half, 0)), [mat], [0, 0], point_lights=[light],
                      camera=cam, max_depth=2)


def plane_points(scene):
    """World points of the plane z = 0 seen through each pixel centre of ``scene``'s camera."""
    cam = scene.camera
    py, px = np.mgrid[0:cam.height, 0:cam.width]
    d = cam.ray_directions(px.ravel() + 0.5, py.ravel() + 0.5)
    o = cam.origin
    return o + (-o[2] / d[:, 2])[:, None] * d


def cube_inside(skip=()):
    """Triangles of the faces of the cube [-1, 1]^3 with their front sides inwards, but the
    faces ``(axis, side)`` in ``skip``."""
    faces = []
    for axis in range(3):
        for s in (-1.0, 1.0):
            if (axis, s) in skip:
                continue
            c = np.zeros(3)
            c[axis] = s
            u = np.zeros(3)
            v = np.zeros(3)
            u[(axis + 1) % 3] = 1.0
            v[(axis + 2) % 3] = 1.0
            # front side (u x v) must point inwards, i.e. along -s * axis
            faces += quad(c, u, v) if s < 0 else quad(c, v, u)
    return faces


def closed_box(albedo=0.5, radiance=1.0, max_depth=-1, res=32):
    """The furnace: the inside of the cube [-1, 1]^3, every face emitting ``radiance`` inwards
    with diffuse ``albedo``; the camera at the centre sees exactly the face z = 1 (fov 90)."""
    faces = cube_inside()
    mat = Material("box", reflectance=np.full(3, albedo), twosided=False)
    cam = Camera(lookat((0, 0, 0), (0, 0, 1), (0, 1, 0)), fov_x=90.0, width=res, height=res, near=1e-3)
    return make_scene(faces, [mat], [0] * len(faces), tri_emission=np.full((len(faces), 3), radiance),
                      camera=cam, max_depth=max_depth)


def occluded_scene(res=16, max_depth=3):
    """A floor under a square area light with a floating square between them: a hard shadow
    and its penumbra on the floor, one bounce of indirect light."""
    floor = quad((0, 0, 0), (2, 0, 0), (0, 2, 0))
    blocker = quad((0.3, 0, 0.6), (0.35, 0, 0), (0, 0.35, 0))
    wall = quad((-2, 0, 1), (0, 0, 1), (0, 2, 0))  # facing +x: bounces light back
    light = quad((0, 0, 1.6), (0, 0.3, 0), (0.3, 0, 0))  # front side -z
    tris = np.concatenate([floor, blocker, wall, light])
    mats = [Material("grey", reflectance=np.full(3, 0.7), twosided=True), Material("light", reflectance=np.zeros(3))]
    em = np.zeros((8, 3))
    em[6:] = (8.0, 8.0, 8.0)
    cam = Camera(lookat((0.5, -2.2, 2.2), (0, 0, 0.3), (0, 0, 1)), fov_x=60.0, width=res, height=res)
    return make_scene(tris, mats, [0, 0, 0, 0, 0, 0, 1, 1], tri_emission=em, camera=cam, max_depth=max_depth)


def plane_scene(albedo=0.6, res=32, half=2.0, occluder=None, **lights):
    """The diffuse square z = 0 of ``plane_with_point_light`` seen from (0, 0, 3), lit by the
    lights given as Scene fields (``spot_lights=``, ``directional_lights=``, ``environment=``);
    ``occluder`` (centre, half-size): a two-sided black square parallel to the plane."""
    tris = [quad((0, 0, 0), (half, 0, 0), (0, half, 0))]
    mats = [Material("plane", reflectance=np.full(3, albedo))]
    tm = [0, 0]
    if occluder is not None:
        c, h = occluder
        tris.append(quad(c, (h, 0, 0), (0, h, 0)))
        mats.append(Material("occluder", reflectance=np.zeros(3), twosided=True))
        tm += [1, 1]
    cam = Camera(lookat((0, 0, 3.0), (0, 0, 0), (0, 1, 0)), fov_x=60.0, width=res, height=res)
    return make_scene(np.concatenate(tris), mats, tm, camera=cam, max_depth=2).replace(**lights)


WINDOW = 0.3  #: half-size of the window of ``window_room``


def window_room(res=24, max_depth=3, albedo=0.6, sun=None, environment=None):
    """A Bitterli-style interior lit only through a window: the inside of the box [-1, 1]^3
    (faces towards the inside, one-sided) with a square opening |x|, |y| < WINDOW in the
    ceiling z = 1; a sun (:class:`DirectionalLight`) and / or an environment outside.  The
    camera stands near the wall y = -1 looking down at the floor."""
    faces = cube_inside(skip=((2, 1.0),))  # no ceiling: it is built around the window below
    # the ceiling around the window, facing down (-z): four strips
    w = WINDOW
    for cx, cy, hx, hy in [(0, (1 + w) / 2, 1, (1 - w) / 2), (0, -(1 + w) / 2, 1, (1 - w) / 2),
                           ((1 + w) / 2, 0, (1 - w) / 2, w), (-(1 + w) / 2, 0, (1 - w) / 2, w)]:
        faces += quad((cx, cy, 1.0), (0, hy, 0), (hx, 0, 0))
    mat = Material("walls", reflectance=np.full(3, albedo))
    cam = Camera(lookat((0, -0.95, 0.6), (0.3, 0.3, -1), (0, 0, 1)), fov_x=80.0, width=res, height=res, near=1e-3)
    return make_scene(faces, [mat], [0] * len(faces), camera=cam, max_depth=max_depth, name="window-room").replace(
        directional_lights=(sun,) if sun is not None else (), environment=environment)
def random_envmap(h=8, w=16, seed=0):
    """A lat-long environment image (h, w, 3) float32: random texels, one sun-like bright
    texel and a black ground row."""
    rng = np.random.default_rng(seed)
    img = rng.random((h, w, 3)).astype(np.float32) ** 3
    img[2, 5] = (40, 30, 20)  # a sun-like bright texel
    img[h - 1] = 0  # a black ground row
    return img


def light_kinds_room(environment_image, res=12):
    """:func:`window_room` lit by every light kind at once: a sun and an environment
    (``environment_image``, lat-long RGB) through the window, a point light and a spot inside."""
    from aic_cl.scene import DirectionalLight, EnvironmentLight, PointLight, SpotLight
    scene = window_room(res=res, sun=DirectionalLight((0.3, 0.2, -1), (3, 3, 3)),
                        environment=EnvironmentLight(image=environment_image))
    return scene.replace(point_lights=(PointLight((0, 0, 0), (0.5, 0.5, 0.5)),),
                         spot_lights=(SpotLight((0.5, 0.5, 0.5), (0, 0, -1), (2, 2, 2), 0.6, 0.3),))


@contextlib.contextmanager
def ic_sampling(scene, **settings):
    """A job started on ``scene`` (``RenderSettings(**settings)``), ic's mixture for it, and
    the receivers and mixture on the device: yields ``(job, mix, dr, dm)``; the job's tracer
    is closed afterwards."""
    from aic_cl.methods import get_method
    from aic_cl.frame import prepare_frame
    from aic_cl.sample import DeviceMixture, DeviceReceivers
    from aic_cl.settings import RenderSettings
    job = prepare_frame(scene, RenderSettings(**settings))
    try:
        mix = get_method("ic").cache(job).mixture
        q = job.queue
        yield job, mix, DeviceReceivers(q, job.receivers, glossy=job.device_vpls.glossy,
                                          depth_limit=job.device_vpls.depth_limit,
                                          aniso=job.device_vpls.aniso), DeviceMixture(q, mix)
    finally:
        job.tracer.close()


def glossy_scene(res=16, max_depth=3, exponent=20.0):
    """:func:`occluded_scene` with glossy surfaces: a Phong floor (kd 0.4 + ks 0.4), a
    metal-like wall (lobe only, ks 0.8, exponent 2x) and the diffuse blocker, so glossy
    receivers, glossy VPLs and lobe-only VPLs (W = 0) all occur."""
    base = occluded_scene(res=res, max_depth=max_depth)
    mats = [Material("floor", reflectance=np.full(3, 0.4), kind="phong", specular=np.full(3, 0.4), exponent=exponent,
                     twosided=True),
            Material("light", reflectance=np.zeros(3)),
            Material("grey", reflectance=np.full(3, 0.7), twosided=True),
            Material("metal", reflectance=np.zeros(3), kind="phong", specular=(0.8, 0.7, 0.5), exponent=2 * exponent,
                     twosided=True)]
    return base.replace(materials=tuple(mats), tri_material=np.array([0, 0, 2, 2, 3, 3, 1, 1], np.int32),
                        name="glossy")


def mitsuba_scene(res=16, max_depth=3, alpha=0.2):
    """:func:`occluded_scene` with Mitsuba 3's material families: a roughplastic floor (GGX,
    ``alpha``), a smooth plastic blocker, a roughconductor wall (Beckmann, copper) and, for
    delta bounces, a smooth conductor "mirror" replacing the blocker's underside material
    when ``max_depth`` allows paths to reach it (both sides of the blocker: one each)."""
    from aic_cl.scene.mitsuba.bsdfs import CONDUCTOR_PRESETS
    base = occluded_scene(res=res, max_depth=max_depth)
    cu = CONDUCTOR_PRESETS["Cu"]
    mats = [Material("floor", reflectance=(0.6, 0.5, 0.4), kind="roughplastic", specular=np.ones(3), alpha=alpha,
                     distribution="ggx", twosided=True),
            Material("light", reflectance=np.zeros(3)),
            Material("coat", reflectance=(0.3, 0.6, 0.3), kind="plastic", specular=np.ones(3), twosided=True),
            Material("metal", reflectance=np.zeros(3), kind="roughconductor", specular=np.ones(3), alpha=2 * alpha,
                     cond_eta=cu[0], cond_k=cu[1], twosided=True),
            Material("mirror", reflectance=np.zeros(3), kind="conductor", specular=np.ones(3), cond_eta=cu[0],
                     cond_k=cu[1], twosided=True)]
    return base.replace(materials=tuple(mats), tri_material=np.array([0, 0, 2, 4, 3, 3, 1, 1], np.int32),
                        name="mitsuba-materials")


def region_points(rng, radius, k, cone):
    """``k`` positions uniform in the ball of ``radius`` about the origin and unit normals
    uniform in the cone of half-angle ``cone`` about +z: receivers a cache point's bound covers."""
    offs = rng.standard_normal((k, 3))
    offs *= (radius * rng.random(k) ** (1 / 3) / np.linalg.norm(offs, axis=1))[:, None]
    theta = np.arccos(1 - rng.random(k) * (1 - np.cos(cone)))
    phi = rng.uniform(0, 2 * np.pi, k)
    nrm = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=1)
    return offs, nrm


def bound_and_region_values(rng, vpls, clamp, radius=0.25, k=400):
    """A diffuse cache point at the origin (normal +z) with a region of ``radius``: its bounded
    luminances towards ``vpls`` (m,), and the unoccluded luminances (k, m) at ``k`` receivers
    of that region (:func:`region_points`), both from the float64 twins."""
    from aic_cl import contrib
    from aic_cl.points import Receivers
    centre = Receivers([[0, 0, 0]], [[0, 0, 1]], np.zeros((1, 3)), [[0.2, 0.3, 0.1]], [0])
    bound = contrib.contrib_bound_lum_np(centre, np.array([radius]), vpls, clamp)[0]
    offs, nrm = region_points(rng, radius, k, contrib.BOUND_CONE)
    pts = Receivers(offs, nrm, offs, np.tile(centre.brdf, (k, 1)), np.arange(k))
    return bound, contrib.contrib_lum_np(pts, vpls, clamp)
