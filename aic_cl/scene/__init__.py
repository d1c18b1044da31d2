"""Scenes: data types and the loaders (Mitsuba XML subset, bare meshes)."""

from .types import Camera, DirectionalLight, EnvironmentLight, Material, PointLight, Scene, SpotLight, Texture
from .loader import load_scene

__all__ = ["Camera", "DirectionalLight", "EnvironmentLight", "Material", "PointLight", "Scene", "SpotLight", "Texture",
           "load_scene"]
