"""A subset of Mitsuba's XML scene format (0.4 / 0.5 camelCase and 2.0 / 3.0 snake_case).

Property names are normalised from camelCase to snake_case (``toWorld`` -> ``to_world``,
``fovAxis`` -> ``fov_axis``, ``maxDepth`` -> ``max_depth``, ``diffuseReflectance`` ->
``diffuse_reflectance``, ``filterType`` -> ``filter_type``, ...), the way Mitsuba 3 upgrades
old files, so both spellings give identical scenes.  ``$name`` is replaced in every attribute
value by the ``load_scene`` parameter or ``<default name= value=>`` of that name.

What is supported, what warns (the element is skipped or approximated and a message goes to
``Scene.warnings`` and the ``aic_cl.scene`` logger), and what is an error (``SceneError``):

=====================================  =========  =====================================================
element / attribute                    outcome    what is done
=====================================  =========  =====================================================
``<default>``, ``$name``               supported  params override defaults; an undefined ``$name`` errors
``<include>``                          warns      skipped
``<alias id= as=>``                    supported  second id for the same object
``<integrator>`` path-like types       supported  ``max_depth`` (default -1); nested integrators searched
``<integrator>`` other types (aov,...)  warns      "not simulated"; max_depth of the first nested
                                                  integrator that has one; ``direct`` means max_depth 2
``<sensor type="perspective">``        supported  fov / fov_axis (x, y, diagonal, smaller, larger) or
                                                  focal_length; near/far clip; to_world; film size
``<sensor type="thinlens">``           warns      treated as a pinhole (no depth of field)
other sensor types (orthographic...)   error      cannot be simulated by a pinhole camera
no ``<sensor>``                        warns      default camera framing the bounding box
film crop / camera scale               warns      crop ignored; non-unit camera scale normalised away
shape ``obj``, ``ply``                 supported  via trimesh; ``name.gz`` tried when ``name`` is missing;
                                                  the file's materials are ignored (as Mitsuba)
shape ``serialized``                   supported  own reader (format v3/v4, zlib), ``shape_index``
shape ``rectangle``/``cube``/          supported  tessellated (see ``aic_cl.scene.shapes``); sphere ``center`` /
``sphere``/``disk``                               ``radius`` / ``to_world``
shape ``instance``/``shapegroup``/     warns      skipped (instancing and other analytic shapes are not
other types (cylinder, ...)                       implemented)
``face_normals``, ``flip_normals``     supported  flat normals; flip both normals and winding
``flip_tex_coords`` (obj)              supported  default true as Mitsuba
missing mesh / texture file            error
NaN / Inf vertex positions             error      names the shape and file
``<bsdf type="diffuse">``              supported  reflectance rgb / srgb / spectrum / float / bitmap / ref
``twosided``                           supported  wraps one bsdf (a second, back-side bsdf warns)
``<bsdf type="phong">``                supported  diffuse_reflectance (0.5) + normalised Phong lobe with
                                                  specular_reflectance (0.2) and exponent (30)
plastic, roughplastic                  supported  Mitsuba 3's coated diffuse model (``aic_cl.bsdf``):
                                                  diffuse_reflectance (0.5), specular_reflectance (1),
                                                  int_ior (polypropylene) / ext_ior (air), nonlinear;
                                                  roughplastic: distribution (beckmann), alpha (0.1);
                                                  plastic warns once: its mirror reflection is
                                                  followed by camera rays and light paths, caustics
                                                  by way of it are missing
conductor, roughconductor              supported  Mitsuba 3's model: eta / k or a ``material`` preset
                                                  (default none: a perfect mirror), specular_reflectance;
                                                  roughconductor: distribution, alpha or alpha_u /
                                                  alpha_v (anisotropy warns: sqrt(alpha_u alpha_v));
                                                  conductor warns once as plastic; unknown presets warn
                                                  and use Al
ward, roughdiffuse, principled         warns      once per type: diffuse with its diffuse_reflectance
(base_color), modifiedphong, irawan               (default 0.5); specular part dropped
conductor (smooth)                     supported  a delta mirror for camera rays and light paths:
                                                  complex Fresnel of eta / k or the preset
dielectric, thindielectric             warns      once per type: camera rays reflect and refract with
                                                  Mitsuba's Fresnel (int_ior/ext_ior, named indices),
                                                  and so do light paths; blocks shadow rays (no
                                                  caustics); docs/DESIGN.md
roughdielectric, null, ...             warns      once per type: opaque black (light reaching it is
                                                  absorbed; it casts shadows); docs/DESIGN.md
kd + ks above 1 (glossy)               warns      ks scaled down to 1 - kd (energy conservation)
mask                                   supported  opacity (value or texture, default 0.5) on the nested
                                                  bsdf: stochastic cut-outs for every ray
bumpmap, normalmap                     supported  nested texture (``map``, ``normalmap``, or the child) and
                                                  ``scale``: perturbed shading normals
coating, blendbsdf, mixturebsdf        warns      the nested bsdf is used; the wrapper's effect dropped
unknown bsdf types                     warns      diffuse 0.5
reflectance outside [0, 1]             warns      clamped (energy conservation)
NaN in any colour / number             error
``<texture type="bitmap">``            supported  OpenImageIO; 8/16-bit = sRGB-encoded unless ``raw``;
                                                  ``filter_type`` bilinear / nearest
texture wrap_mode / to_uv / u,vscale   warns      ignored (repeat, identity)
other texture types (checkerboard...)  warns      constant: checkerboard mean, else 0.5
``<emitter type="area">`` in a shape   supported  ``radiance`` -> that shape's triangles (front side)
zero-area area light                   error
negative / NaN radiance or intensity   error
``<emitter type="point">``             supported  ``position`` or ``to_world``; ``intensity``
``<emitter type="spot">``              supported  ``intensity``, ``cutoff_angle`` (20), ``beam_width``
                                                  (3/4 cutoff; above cutoff warns, clamped); ``to_world``
                                                  or ``position`` / ``target``; ``texture`` warns, ignored
``<emitter type="directional">``       supported  ``irradiance``; ``direction`` or ``to_world`` (+z)
``<emitter type="constant">``          supported  ``radiance``
``<emitter type="envmap">``            supported  ``filename`` (OpenImageIO, at least 2x2), ``scale``,
                                                  ``to_world``; Mitsuba 3's lat-long mapping, bilinear
missing envmap file                    error      names the file
a second constant / envmap             error      at most one environment per scene
other emitters (sky, sunsky, ...)      warns      "not simulated yet, ignored"
``<medium>``, ``<phase>``, media refs  warns      ignored (no participating media)
no light at all                        error      "no light"
malformed XML                          error      file name, line and column
bad number / boolean                   error      names the element and attribute
=====================================  =========  =====================================================

Spectra are converted to linear sRGB as Mitsuba 3's RGB variants do (see ``aic_cl.scene.spectra``).
Referenced top-level objects (bsdfs, textures) are parsed on first use, in any order; an
unreferenced top-level bsdf or texture is not read (so a missing texture of an unused
bsdf is not an error).

Modules: :mod:`.parser` (XML, parameters, references, properties, the driver),
:mod:`.textures` (colour values and texture plugins), :mod:`.bsdfs`, :mod:`.shapes`,
:mod:`.emitters`, :mod:`.sensor` (camera, film, integrator).
"""

from .parser import camel_to_snake, load_mitsuba_xml
from .sensor import fov_to_x

__all__ = ["load_mitsuba_xml", "camel_to_snake", "fov_to_x"]
