"""aic_cl: many-light global illumination with adaptive importance caching.

Public API (Mitsuba's shape)::

    import aic_cl
    scene = aic_cl.load_scene("scenes/cornell-box/scene.xml", resx=128, resy=128)
    result = aic_cl.render(scene, method="reference", vpls=2048)
    aic_cl.write_image("out.exr", result.image)
"""

__version__ = "0.1.0"

from .errors import AicError, SceneError, SettingsError  # noqa: E402
from .scene import load_scene  # noqa: E402
from .settings import RenderSettings  # noqa: E402
from .render import RenderResult, render  # noqa: E402
from .film import read_image, write_image  # noqa: E402
from .methods import method_names  # noqa: E402

__all__ = ["load_scene", "render", "write_image", "read_image", "RenderSettings", "RenderResult",
           "method_names", "AicError", "SceneError", "SettingsError", "bundled_scene", "__version__"]


def bundled_scene(name: str = "cornell-box") -> str:
    """Path of a scene shipped inside the package (``cornell-box``)."""
    import os
    from importlib import resources
    try:
        path = resources.files("aic_cl.scenes") / name / "scene.xml"
    except ModuleNotFoundError:  # imported from a source tree: the checkout's scenes/
        path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scenes", name, "scene.xml")
    if not os.path.isfile(str(path)):
        raise SceneError(f"no bundled scene named {name!r}")
    return str(path)
