"""solver.preset: a preset sets its values, an explicit field overrides it, an unknown name is refused."""

from __future__ import annotations

import pytest

from femdem_protocol.scene import SceneError, parse_scene, scene_to_dict
from femdem_protocol.scene.presets import PRESETS
from femdem_protocol.scene.solver import Solver

TWO = {"kind": "two-scale", "macro": {"displacements": [{"face": "top", "uy": -0.01}]}}


def _scene(solver: dict):
    return parse_scene(dict(TWO, solver=solver), "test")


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_preset_sets_every_value_it_names(name: str) -> None:
    s = _scene({"preset": name}).solver
    assert s.preset == name
    for section, values in PRESETS[name].items():
        for key, want in values.items():
            assert getattr(getattr(s, section), key) == want, f"solver.{section}.{key}"


def test_presets_differ_from_each_other_and_from_no_preset() -> None:
    dumps = {n: _scene({"preset": n}).solver.model_dump(exclude={"preset"}) for n in PRESETS}
    none = _scene({}).solver.model_dump(exclude={"preset"})
    assert len({repr(d) for d in dumps.values()} | {repr(none)}) == len(PRESETS) + 1


def test_explicit_field_overrides_the_preset() -> None:
    s = _scene({"preset": "accurate", "dem": {"fixed_steps": 123}, "macro": {"tangent": "forward"}}).solver
    assert s.dem.fixed_steps == 123 and s.macro.tangent == "forward"
    # the preset's other values stay
    assert s.dem.strain_per_step == PRESETS["accurate"]["dem"]["strain_per_step"]
    assert s.macro.tolerance == PRESETS["accurate"]["macro"]["tolerance"]


def test_fields_without_preset_keep_their_defaults() -> None:
    s = _scene({}).solver
    assert s.preset is None
    assert s.dem == Solver().dem and s.macro == Solver().macro


def test_preset_scene_round_trips() -> None:
    scene = _scene({"preset": "fast", "dem": {"fixed_steps": 300}})
    again = parse_scene(scene_to_dict(scene), "again")
    assert again == scene


def test_unknown_preset_is_refused_naming_the_field() -> None:
    with pytest.raises(SceneError) as info:
        _scene({"preset": "fastest"})
    assert [e.path for e in info.value.errors] == ["solver.preset"]
    assert "'fast'" in info.value.errors[0].message and "accurate" in info.value.errors[0].message


def test_preset_value_is_still_range_checked_against_explicit_fields() -> None:
    # the preset's own values go through the same checks; an explicit bad value is named
    with pytest.raises(SceneError) as info:
        _scene({"preset": "fast", "dem": {"dt_safety": 1.5}})
    assert [e.path for e in info.value.errors] == ["solver.dem.dt_safety"]
