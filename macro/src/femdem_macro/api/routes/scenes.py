"""``/v1/scenes/examples``: the repository's example scene files, for the dashboard's picker."""

from __future__ import annotations

import tomllib

from fastapi import APIRouter

from ..deps import SettingsDep
from ..schemas import ExampleScene, ExampleScenesPublic

__all__ = ["router"]

router = APIRouter()


@router.get("/examples", response_model=ExampleScenesPublic)
def list_examples(settings: SettingsDep) -> ExampleScenesPublic:
    """Every ``*.toml`` of the scenes folder with its text and kind."""
    examples = []
    for path in sorted(settings.scenes_dir.glob("*.toml")):
        text = path.read_text(encoding="utf-8")
        try:
            kind = tomllib.loads(text).get("kind")
        except tomllib.TOMLDecodeError:
            kind = None
        examples.append(ExampleScene(name=path.stem, kind=kind, toml=text))
    return ExampleScenesPublic(data=examples, count=len(examples))
