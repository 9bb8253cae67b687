"""femdem_protocol.plain: the one numpy → plain-Python conversion (JSON files, job info maps)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from femdem_protocol.plain import json_default, to_plain


def test_to_plain_converts_nested_numpy_and_paths():
    obj = {"a": np.arange(3.0), 1: (np.float32(0.5), np.int64(7), np.bool_(True)), "p": Path("/x/y"),
           "n": None, "b": b"\x00"}
    out = to_plain(obj)
    assert out == {"a": [0.0, 1.0, 2.0], "1": [0.5, 7, True], "p": "/x/y", "n": None, "b": b"\x00"}
    assert type(out["1"][1]) is int and type(out["1"][2]) is bool and type(out["1"][0]) is float


def test_unknown_objects_kept_or_stringified():
    class Thing:
        def __str__(self) -> str:
            return "thing"

    t = Thing()
    assert to_plain([t])[0] is t
    assert to_plain({"k": t}, unknown="str") == {"k": "thing"}


def test_json_default_round_trips_and_refuses_unknown_types():
    obj = {"P": np.eye(2), "x": np.float64(1.5), "out": Path("out")}
    assert json.loads(json.dumps(obj, default=json_default)) == {"P": [[1.0, 0.0], [0.0, 1.0]], "x": 1.5,
                                                                "out": "out"}
    with pytest.raises(TypeError, match="not JSON serialisable: object"):
        json.dumps({"o": object()}, default=json_default)


def test_unknown_mode_is_validated():
    with pytest.raises(ValueError, match="unknown"):
        to_plain({}, unknown="drop")


def test_worker_info_conversion_is_the_shared_one():
    from femdem_rve.worker.kinds import plain

    class Thing:
        def __str__(self) -> str:
            return "thing"

    info = {"dem_s": np.float64(0.5), "n": np.int32(3), "P": np.eye(2), "x": Thing(), "k": (1, 2.0)}
    assert plain(info) == to_plain(info, unknown="str") == {"dem_s": 0.5, "n": 3, "P": [[1.0, 0.0], [0.0, 1.0]],
                                                            "x": "thing", "k": [1, 2.0]}
