"""Scenes: data types and the loaders (Mitsuba XML subset, bare meshes)."""

from .types import Camera, Material, PointLight, Scene, Texture
from .loader import load_scene

__all__ = ["Camera", "Material", "PointLight", "Scene", "Texture", "load_scene"]
