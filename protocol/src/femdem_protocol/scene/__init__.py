"""Scene files: the pydantic models of everything a run needs, their loader and JSON Schema."""

from .limits import DEFAULT_LIMITS, MemoryEstimate, SceneLimits, estimate_memory
from .loader import FieldError, SceneError, load_scene, parse_scene, scene_hash, scene_to_dict
from .model import SCHEMA_VERSION, DemScene, Scene, TwoScaleScene, scene_adapter

__all__ = [
    "SCHEMA_VERSION",
    "DemScene",
    "TwoScaleScene",
    "Scene",
    "scene_adapter",
    "FieldError",
    "SceneError",
    "load_scene",
    "parse_scene",
    "scene_hash",
    "scene_to_dict",
    "json_schema",
    "SceneLimits",
    "DEFAULT_LIMITS",
    "MemoryEstimate",
    "estimate_memory",
]


def json_schema() -> dict:
    """The JSON Schema of a scene file (exported to docs/scene-schema.json)."""
    return scene_adapter.json_schema()
