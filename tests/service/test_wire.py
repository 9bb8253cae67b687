"""Wire encoding: round trips, golden byte vectors, validation at the edge."""
from __future__ import annotations

import msgpack
import numpy as np
import pytest

from femdem_protocol.golden import VECTOR_NAMES, load_vector, message_from_description
from femdem_protocol.messages import (MESSAGE_TYPES, PROTOCOL_VERSION, Cancel, Disconnect, Error,
                                      Failure, Heartbeat, Job, Ready, Result)
from femdem_protocol.wire import ProtocolError, VersionMismatch, decode, encode

SAMPLES = [
    Job(id="c:1", kind="dem", run="r1", gp=3, step=2, attempt=1, timeout_s=5.0,
        snapshot_key="femdem:r1:gp:3:step:1:it0.base", trial_key="femdem:r1:gp:3:step:2:it0.p0",
        params={"dt": 1e-6, "nested": {"a": [1, 2]}}, tangent=True, mode="fixed", trace=True,
        dF=np.array([[[1e-3, 0.0], [2e-4, -1e-3]], [[1e-3 + 2e-5, 0.0], [2e-4, -1e-3]]]),
        substeps_like=np.array([[1e-3, 0.0], [2e-4, -1e-3]]), data=b"\x00\x01"),
    Job(id="c:2"),
    Result(id="c:1", P=np.array([[[1e5, 1.0], [1.0, 2e5]], [[1e5 + 3.0, 1.0], [1.0, 2e5]]]),
           tangent=np.arange(16.0).reshape(2, 2, 2, 2), trial_key="k", info={"steps": 10},
           runs=[{"steps": 9, "converged": True}], worker="w", attempt=2, data=b"x" * 1000),
    Failure(id="c:1", code="poison", error="lost 3 times", attempts=3),
    Ready(worker="w1", capacity=3, threads=2, kinds=["dem", "noop"], host="h", pid=12),
    Heartbeat(), Cancel(run="r1", jobs=["a", "b"]), Disconnect(reason="bye", handback=["a"], final=False),
    Error(id="x", code="version", message="nope"),
]


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: m.op)
def test_round_trip(msg):
    frames = encode(msg)
    out = decode([bytes(f) for f in frames])
    assert type(out) is type(msg) and out == msg


def test_every_op_sampled():
    assert {m.op for m in SAMPLES} == set(MESSAGE_TYPES)


def test_header_layout_and_raw_array_frames():
    job = SAMPLES[0]
    frames = [bytes(f) for f in encode(job)]
    header = msgpack.unpackb(frames[0])
    assert header["op"] == "job" and header["v"] == list(PROTOCOL_VERSION) and header["id"] == "c:1"
    assert header["a"]["dF"] == ["<f8", [2, 2, 2], 1]
    assert header["f"]["tangent"] is True and header["f"]["mode"] == "fixed" and header["f"]["trace"] is True
    assert frames[1] == job.dF.astype("<f8").tobytes()
    assert frames[header["b"]["data"]] == b"\x00\x01"


def test_array_is_decoded_without_copy():
    frames = [bytes(f) for f in encode(SAMPLES[0])]
    out = decode(frames)
    assert not out.dF.flags.owndata  # a view on the received frame


@pytest.mark.parametrize("name", VECTOR_NAMES)
def test_golden_vectors(name):
    desc, frames = load_vector(name)
    msg = message_from_description(desc)
    assert [bytes(f) for f in encode(msg)] == frames, f"encoding of {name} changed: protocol break"
    assert decode(frames) == msg


def _hdr(frames, **change):
    h = msgpack.unpackb(bytes(frames[0]))
    h.update(change)
    return [msgpack.packb(h), *frames[1:]]


def _with_array(frames, name, value):
    """``frames`` of a message with array ``name``'s descriptor and frame replaced by ``value``'s."""
    h = msgpack.unpackb(bytes(frames[0]))
    index = h["a"][name][2]
    h["a"][name] = ["<f8", list(value.shape), index]
    out = [msgpack.packb(h), *frames[1:]]
    out[index] = value.astype("<f8").tobytes()
    return out


def _bad_cases():
    job = [bytes(f) for f in encode(SAMPLES[0])]
    h = msgpack.unpackb(job[0])
    no_field = dict(h, f={k: v for k, v in h["f"].items() if k != "kind"})
    no_field["f"] = dict(no_field["f"])
    wrong_type = dict(h, f=dict(h["f"], gp="three"))
    wrong_len = dict(h, a={"dF": ["<f8", [3, 3], 1]})
    wrong_dtype = dict(h, a={"dF": ["<f4", [2, 2], 1]})
    return {
        "empty": ([], "malformed"),
        "not msgpack": ([b"\xc1\xc1garbage"], "malformed"),
        "not a map": ([msgpack.packb([1, 2])], "malformed"),
        "unknown op": (_hdr(job, op="launch_missiles"), "unknown_op"),
        "no version": ([msgpack.packb({k: v for k, v in h.items() if k != "v"}), *job[1:]], "malformed"),
        "truncated": (job[:2], "malformed"),
        "missing required": ([msgpack.packb(dict(h, op="failure", f={"code": 1}))], "malformed"),
        "wrong type": ([msgpack.packb(wrong_type), *job[1:]], "malformed"),
        "wrong array bytes": ([msgpack.packb(wrong_len), *job[1:]], "malformed"),
        "wrong dtype": ([msgpack.packb(wrong_dtype), *job[1:]], "malformed"),
        "extra frame": ([*job, b"x"], "malformed"),
        "dF not stacked": (_with_array(job, "dF", np.zeros((2, 2))), "malformed"),
        "dF stack too long": (_with_array(job, "dF", np.zeros((10, 2, 2))), "malformed"),
        "dF empty stack": (_with_array(job, "dF", np.zeros((0, 2, 2))), "malformed"),
        "dF 3x3": (_with_array(job, "dF", np.zeros((1, 3, 3))), "malformed"),
        "substeps_like stacked": (_with_array(job, "substeps_like", np.zeros((1, 2, 2))), "malformed"),
        "unknown mode": ([msgpack.packb(dict(h, f=dict(h["f"], mode="sideways"))), *job[1:]], "malformed"),
        "tangent not bool": ([msgpack.packb(dict(h, f=dict(h["f"], tangent=1))), *job[1:]], "malformed"),
    }


@pytest.mark.parametrize("case", list(_bad_cases()))
def test_malformed_messages_raise_protocol_error(case):
    frames, code = _bad_cases()[case]
    with pytest.raises(ProtocolError) as info:
        decode(frames)
    assert info.value.code == code
    assert str(info.value)


def test_error_names_the_field():
    frames = [bytes(f) for f in encode(SAMPLES[0])]
    h = msgpack.unpackb(frames[0])
    h["f"]["gp"] = "three"
    with pytest.raises(ProtocolError, match="'gp'") as info:
        decode([msgpack.packb(h), *frames[1:]])
    assert info.value.request_id == "c:1"


def test_major_version_mismatch_and_minor_tolerated():
    frames = [bytes(f) for f in encode(SAMPLES[1])]
    with pytest.raises(VersionMismatch) as info:
        decode(_hdr(frames, v=[3, 0]))
    assert info.value.code == "version" and info.value.request_id == "c:2"
    newer = _hdr(frames, v=[2, 7])
    h = msgpack.unpackb(newer[0])
    h["f"]["field_from_the_future"] = 1
    assert decode([msgpack.packb(h)]) == SAMPLES[1]


def test_oversized_message():
    frames = encode(Job(id="big", data=b"x" * 10_000))
    with pytest.raises(ProtocolError) as info:
        decode(frames, max_bytes=1000)
    assert info.value.code == "oversized"


def test_no_pickle_in_protocol_sources():
    import pathlib

    import femdem_protocol

    root = pathlib.Path(femdem_protocol.__file__).parent
    for path in [*root.glob("*.py"), *root.glob("store/*.py")]:
        text = path.read_text()
        assert "import pickle" not in text and "pickle." not in text, path


def test_batches_split_and_a_bad_member_does_not_hide_the_others():
    from femdem_protocol.wire import decode_many, encode_many

    good = encode_many(SAMPLES[:3])
    bad_member = [bytes(f) for f in encode(SAMPLES[1])]
    bad_member = _hdr(bad_member, f={"kind": 5})  # wrong type, but the header itself is readable
    frames = [*[bytes(f) for f in good], *bad_member, *[bytes(f) for f in encode(SAMPLES[5])]]
    out = decode_many(frames)
    assert [type(m).__name__ for m, _ in out] == ["Job", "Job", "Result", "ProtocolError", "Heartbeat"]
    assert out[0][0] == SAMPLES[0] and out[2][0] == SAMPLES[2]
    unreadable = decode_many([*[bytes(f) for f in encode(SAMPLES[1])], b"\xc1", b"more"])
    assert isinstance(unreadable[-1][0], ProtocolError) and len(unreadable) == 2


def test_shape_errors_name_the_field_and_the_allowed_shape():
    frames = _with_array([bytes(f) for f in encode(SAMPLES[0])], "dF", np.zeros((2, 2)))
    with pytest.raises(ProtocolError, match=r"'dF' of shape \(2, 2\) must be \(k, 2, 2\) with 1 <= k <= 9") as info:
        decode(frames)
    assert info.value.path == "a.dF" and info.value.request_id == "c:1"
    res = _with_array([bytes(f) for f in encode(SAMPLES[2])], "tangent", np.zeros((2, 2)))
    with pytest.raises(ProtocolError, match=r"'tangent' of shape \(2, 2\) must be \(2, 2, 2, 2\)"):
        decode(res)


def test_mode_error_lists_the_modes():
    frames = [bytes(f) for f in encode(SAMPLES[0])]
    h = msgpack.unpackb(frames[0])
    h["f"]["mode"] = "sideways"
    with pytest.raises(ProtocolError, match=r"'mode' = 'sideways' must be one of \['relax', 'fixed'\]") as info:
        decode([msgpack.packb(h), *frames[1:]])
    assert info.value.path == "f.mode"
    h["f"]["mode"] = None  # None: the parameters decide
    assert decode([msgpack.packb(h), *frames[1:]]).mode is None
