"""The parser core: XML with line numbers, ``<default>`` / ``$name`` parameters, ids,
aliases and references, typed properties and transforms, and the driver that hands each
top-level element to its plugin kind (:mod:`.shapes`, :mod:`.emitters`, :mod:`.sensor`;
bsdfs and textures are parsed on first reference, :mod:`.bsdfs`, :mod:`.textures`).
"""

from __future__ import annotations

import math
import os
import re
import xml.parsers.expat as expat
import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING

import numpy as np

from ...errors import SceneError
from ..builder import Diagnostics, SceneBuilder
from ..transforms import parse_floats, parse_transform_ops
from .emitters import emitter
from .sensor import integrator, sensor
from .shapes import shape

if TYPE_CHECKING:
    from .bsdfs import _Bsdf

__all__ = ["Parser", "load_mitsuba_xml", "camel_to_snake"]

_VAR = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")
_CAMEL = re.compile(r"(?<=[a-z0-9])([A-Z])")

PROPERTY_TAGS = {"string", "float", "integer", "boolean", "rgb", "srgb", "color", "spectrum", "blackbody",
                 "point", "vector", "transform"}


def camel_to_snake(name: str) -> str:
    return _CAMEL.sub(r"_\1", name).lower()


class Parser:
    """One XML file being read: its parameters, ids and diagnostics, the helpers that read
    attributes and properties, and the driver that hands each element to its plugin kind."""

    def __init__(self, path: str, params: dict):
        self.path = path
        self.folder = os.path.dirname(os.path.abspath(path))
        self.label = os.path.basename(path)
        self.diag = Diagnostics()
        self.lines: dict[int, int] = {}
        self.params: dict[str, str] = {}
        self.used_params: set[str] = set()  # the $names the file uses, and its <default>s
        self.user_params = {k: _param_str(v) for k, v in params.items()}
        self.builder = SceneBuilder(self.label, self.diag)
        self.objects: dict[str, ET.Element] = {}  # top-level id -> element
        self.bsdf_cache: dict[int, _Bsdf] = {}
        self.texture_cache: dict[int, object] = {}
        self.bsdf_in_progress: set[int] = set()

    # ---- errors and attributes ---------------------------------------------------
    def where(self, el: ET.Element) -> str:
        attrs = "".join(f' {k}="{el.get(k)}"' for k in ("type", "name", "id") if el.get(k) is not None)
        line = self.lines.get(id(el))
        return f"<{el.tag}{attrs}>" + (f" (line {line})" if line else "")

    def fail(self, el: ET.Element, msg: str):
        raise SceneError(f"{self.label}: {self.where(el)}: {msg}")

    def warn(self, msg: str, key=None):
        self.diag.warn(f"{self.label}: {msg}", key=key)

    def sub(self, el: ET.Element, s: str) -> str:
        if "$" not in s:
            return s

        def rep(m):
            n = m.group(1)
            self.used_params.add(n)
            if n in self.params:
                return self.params[n]
            self.fail(el, f"parameter '${n}' is not defined (no <default name=\"{n}\"> and not passed to load_scene)")

        return _VAR.sub(rep, s)

    def attr(self, el: ET.Element, name: str, default=None):
        v = el.get(name)
        if v is None:
            return default
        return self.sub(el, v)

    # ---- properties ------------------------------------------------------------
    def props(self, el: ET.Element) -> dict[str, ET.Element]:
        out = {}
        for c in el:
            if c.tag in PROPERTY_TAGS or c.get("name") is not None:
                n = self.attr(c, "name")
                if n is None:
                    if c.tag in PROPERTY_TAGS:
                        self.fail(c, "property without a 'name' attribute")
                    continue
                out[camel_to_snake(n)] = c
        return out

    def value_of(self, el: ET.Element) -> str:
        v = self.attr(el, "value")
        if v is None:
            self.fail(el, "missing attribute 'value'")
        return v

    def get_float(self, props, name, default):
        el = props.get(name)
        if el is None:
            return default
        s = self.value_of(el)
        try:
            v = float(s)
        except ValueError:
            self.fail(el, f"value {s!r} is not a number")
        if math.isnan(v):
            self.fail(el, "value is NaN")
        return v

    def get_int(self, props, name, default):
        el = props.get(name)
        if el is None:
            return default
        s = self.value_of(el)
        try:
            f = float(s)
            if f != int(f):
                raise ValueError
            return int(f)
        except (ValueError, OverflowError):
            self.fail(el, f"value {s!r} is not an integer")

    def get_bool(self, props, name, default):
        el = props.get(name)
        if el is None:
            return default
        s = self.value_of(el).strip().lower()
        if s in ("true", "1", "yes"):
            return True
        if s in ("false", "0", "no"):
            return False
        self.fail(el, f"value {s!r} is not a boolean (true/false)")

    def get_str(self, props, name, default):
        el = props.get(name)
        if el is None:
            return default
        return self.value_of(el)

    def get_point(self, props, name, default):
        el = props.get(name)
        if el is None:
            return default
        return self.vec3(el, "value", 0.0)

    def vec3(self, el, attr_name, comp_default):
        s = self.attr(el, attr_name)
        try:
            if s is not None:
                v = parse_floats(s)
                if len(v) == 1:
                    v = v * 3
            else:
                v = [float(self.attr(el, c, comp_default)) for c in "xyz"]
        except (ValueError, TypeError):
            self.fail(el, "expects three numbers (x, y, z or value)")
        if len(v) != 3:
            self.fail(el, f"expects three numbers, got {len(v)}")
        if not np.all(np.isfinite(v)):
            self.fail(el, "value is NaN or infinite")
        return np.array(v, np.float64)

    def get_transform(self, props, name="to_world") -> np.ndarray:
        el = props.get(name)
        if el is None:
            return np.eye(4)
        if el.tag != "transform":
            self.fail(el, "expected a <transform>")
        kids = list(el)

        def getter(c):
            return lambda a, d: self.attr(c, a, d)

        def fail(i, msg):
            self.fail(kids[i], msg)

        return parse_transform_ops([(c.tag, getter(c)) for c in kids], fail)

    # ---- references ----------------------------------------------------------------
    def resolve_ref(self, c):
        rid = self.attr(c, "id")
        if rid is None:
            self.fail(c, "missing attribute 'id'")
        tgt = self.objects.get(rid)
        if tgt is None:
            self.fail(c, f"reference to unknown id '{rid}'")
        return tgt

    # ---- driver ------------------------------------------------------------------
    def parse(self):
        try:
            with open(self.path, "rb") as fh:
                data = fh.read()
        except OSError as e:
            raise SceneError(f"{self.label}: cannot read scene file '{self.path}': {e.strerror or e}") from None
        root = self._parse_xml(data)
        if root.tag != "scene":
            raise SceneError(f"{self.label}: the root element is <{root.tag}>, expected <scene>")
        # defaults, then parameters
        for c in root:
            if c.tag == "default":
                n, v = c.get("name"), c.get("value")
                if n is None or v is None:
                    self.fail(c, "<default> needs 'name' and 'value'")
                self.params[n] = v
                self.used_params.add(n)
        self.params.update(self.user_params)
        # ids
        for c in root.iter():
            if c.tag in ("bsdf", "texture", "shape", "emitter", "medium", "spectrum", "rgb"):
                cid = c.get("id")
                if cid is not None:
                    cid = self.sub(c, cid)
                    if cid in self.objects and c.tag in ("bsdf", "texture"):
                        self.fail(c, f"duplicate id '{cid}'")
                    self.objects.setdefault(cid, c)
        for c in root:
            if c.tag == "alias":
                a, b = self.attr(c, "id"), self.attr(c, "as")
                if a not in self.objects:
                    self.fail(c, f"alias of unknown id '{a}'")
                self.objects[b] = self.objects[a]

        camera = None
        max_depth = -1
        seen_integrator = False
        for c in root:
            tag = c.tag
            if tag in ("default", "alias", "bsdf", "texture", "spectrum", "rgb"):
                continue
            if tag == "include":
                self.warn(f"{self.where(c)}: <include> is not supported; the included file is skipped")
            elif tag == "integrator":
                if seen_integrator:
                    self.warn(f"{self.where(c)}: a second <integrator> is ignored")
                    continue
                seen_integrator = True
                max_depth = integrator(self, c)
            elif tag == "sensor":
                if camera is not None:
                    self.warn(f"{self.where(c)}: only the first <sensor> is used")
                    continue
                camera = sensor(self, c)
            elif tag == "shape":
                shape(self, c)
            elif tag == "emitter":
                emitter(self, c)
            elif tag in ("medium", "phase", "volume"):
                self.warn("participating media are not simulated; <medium> ignored", key=("medium",))
            else:
                self.warn(f"{self.where(c)}: unknown element <{tag}> ignored", key=("tag", tag))
        size = (768, 576)  # Mitsuba's default film, for the default camera
        return self.builder.build(
            camera, size, max_depth,
            name=os.path.splitext(self.label)[0] if self.label != "scene.xml" else os.path.basename(self.folder),
            path=os.path.abspath(self.path), params=self.params, param_names=self.used_params,
        )

    def _parse_xml(self, data: bytes) -> ET.Element:
        p = expat.ParserCreate()
        stack: list[ET.Element] = []
        root: list[ET.Element] = []

        def start(tag, attrs):
            e = ET.Element(tag, attrs)
            self.lines[id(e)] = p.CurrentLineNumber
            if stack:
                stack[-1].append(e)
            else:
                root.append(e)
            stack.append(e)

        def end(tag):
            stack.pop()

        p.StartElementHandler = start
        p.EndElementHandler = end
        try:
            p.Parse(data, True)
        except expat.ExpatError as e:
            raise SceneError(
                f"{self.label}: malformed XML at line {e.lineno}, column {e.offset + 1}: "
                f"{expat.ErrorString(e.code)}"
            ) from None
        if not root:
            raise SceneError(f"{self.label}: empty XML document")
        self._root = root[0]
        return root[0]


def _param_str(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def load_mitsuba_xml(path: str, params: dict):
    """Parse a Mitsuba XML file into a :class:`~aic_cl.scene.types.Scene`."""
    return Parser(path, params).parse()
