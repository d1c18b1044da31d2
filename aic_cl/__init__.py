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
from .driver import RenderResult  # noqa: E402
from .film import read_image, write_image  # noqa: E402
from .methods import method_names  # noqa: E402

__all__ = ["load_scene", "render", "write_image", "read_image", "RenderSettings", "RenderResult",
           "method_names", "AicError", "SceneError", "SettingsError", "bundled_scene", "__version__"]


def render(scene, method: str = "reference", settings: RenderSettings | None = None, client=None, *,
           executor=None, instruments=None, **overrides) -> RenderResult:
    """Render ``scene`` with ``method``.

    Parameters
    ----------
    scene : from :func:`aic_cl.load_scene`
    method : a registered method name (``aic_cl.methods.method_names()``)
    settings : a :class:`RenderSettings`; keyword ``overrides`` replace its fields
        (``render(scene, vpls=4096, width=128, height=128)``)
    client : a ``dask.distributed.Client``: the image tiles render as its tasks, the rest
        here (:mod:`aic_cl.distributed`); the image is bitwise the one rendered without it
    executor : where the tiles run instead (:mod:`aic_cl.executor`); not with ``client``
    instruments : an :class:`aic_cl.instruments.Instruments` that times the stages and
        hears of every ray batch (a profiler's hook)

    Returns
    -------
    RenderResult with ``.image`` (H, W, 3) float32 and ``.stats`` (see DESIGN.md)
    """
    from . import driver

    if client is not None:
        if executor is not None:
            raise SettingsError("render: give a client or an executor, not both")
        from .distributed import DaskExecutor
        executor = DaskExecutor(client)
    return driver.render(scene, method, settings, executor=executor, instruments=instruments, **overrides)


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
