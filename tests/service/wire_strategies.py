"""Hypothesis strategies of hostile multipart messages (shared by the wire and socket fuzz tests).

A drawn value is a list of frames (bytes). The strategies cover: random bytes; random msgpack
structures (any nesting of nil, bool, ints up to 2^64, floats incl. nan/inf, str, bin, lists, maps);
headers of every op with each envelope and field value replaced by a random structure; array
descriptors with wrong dtypes, huge or negative shapes and frame indices; truncated, missing and
extra frames; several messages concatenated (a batch) with one of them broken.
"""
from __future__ import annotations

import msgpack
import numpy as np
from hypothesis import strategies as st

from femdem_protocol.messages import MESSAGE_TYPES, Cancel, Disconnect, Error, Failure, Heartbeat, Job, Ready, Result
from femdem_protocol.wire import encode

__all__ = ["msgpack_values", "valid_messages", "frame_lists", "VALID"]

_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(2 ** 63), 2 ** 64 - 1), st.floats(),
    st.text(max_size=12), st.binary(max_size=12),
    st.sampled_from(["", "job", "result", "ready", "disconnect", "<f8", "<f4", "dF", "P", "data"]))

#: any msgpack-encodable structure, nested up to a few levels
msgpack_values = st.recursive(
    _scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.one_of(st.text(max_size=8), st.binary(max_size=4)), inner,
                                            max_size=4)),
    max_leaves=12)

VALID = [
    Job(id="c:1", kind="noop", run="r", gp=1, step=2, timeout_s=5.0, params={"x": 1},
        dF=np.eye(2)[None], data=b"\x00\x01"),
    Result(id="c:1", P=np.ones((1, 2, 2)), trial_key="k", info={"steps": 3}, worker="w", attempt=1,
           data=b"abc"),
    Failure(id="c:1", code="error", error="e", retryable=True, attempt=1),
    Ready(worker="w", capacity=2, threads=1, kinds=["noop"]),
    Heartbeat(id="h"), Cancel(run="r", jobs=["a"]), Disconnect(reason="r", handback=["a"], final=False),
    Error(id="x", code="malformed", message="m"),
]

valid_messages = st.sampled_from(VALID)


def _frames(msg) -> list[bytes]:
    return [bytes(f) for f in encode(msg)]


@st.composite
def _mutated(draw) -> list[bytes]:
    """A valid message with one part of its header (or its frame list) replaced."""
    msg = draw(valid_messages)
    frames = _frames(msg)
    header = msgpack.unpackb(frames[0], raw=False)
    where = draw(st.sampled_from(["envelope", "field", "array", "bytes", "frames", "drop"]))
    if where == "envelope":
        header[draw(st.sampled_from(["op", "v", "id", "f", "a", "b"]))] = draw(msgpack_values)
    elif where == "field":
        names = [n for n in MESSAGE_TYPES[header["op"]].__dataclass_fields__ if n != "id"] or ["x"]
        header.setdefault("f", {})[draw(st.sampled_from(names))] = draw(msgpack_values)
    elif where == "array":
        desc = draw(st.one_of(
            msgpack_values,
            st.tuples(st.sampled_from(["<f8", "<f4", ">f8", "|O", "<c16"]),
                      st.lists(st.integers(-3, 2 ** 62), max_size=6),
                      st.integers(-2, 6)).map(list)))
        header.setdefault("a", {})[draw(st.sampled_from(["dF", "P", "zz"]))] = desc
    elif where == "bytes":
        header.setdefault("b", {})[draw(st.sampled_from(["data", "zz"]))] = draw(msgpack_values)
    elif where == "drop":
        header.pop(draw(st.sampled_from(["op", "v", "id", "f", "a", "b"])), None)
    raw = msgpack.packb(header, use_bin_type=True)
    rest = frames[1:]
    if where == "frames" or draw(st.booleans()):
        rest = draw(st.one_of(
            st.just(rest[:-1]),                                   # truncated
            st.just(rest + [b"extra"]),                           # one too many
            st.lists(st.binary(max_size=40), max_size=4),         # replaced
            st.just([r[: len(r) // 2] for r in rest]),            # short frames
        ))
    return [raw, *rest]


@st.composite
def _raw_msgpack(draw) -> list[bytes]:
    head = msgpack.packb(draw(msgpack_values), use_bin_type=True)
    return [head, *draw(st.lists(st.binary(max_size=32), max_size=3))]


def _cut(frames: list[bytes], k: int) -> list[bytes]:
    """The header frame truncated to ``k`` bytes (a msgpack stream cut short)."""
    return [frames[0][:k], *frames[1:]]


@st.composite
def frame_lists(draw) -> list[bytes]:
    """One hostile multipart message (as the ROUTER delivers it after the identity frame)."""
    kind = draw(st.sampled_from(["bytes", "msgpack", "mutated", "truncated", "batch", "valid"]))
    if kind == "bytes":
        return draw(st.lists(st.binary(max_size=64), min_size=0, max_size=5))
    if kind == "msgpack":
        return draw(_raw_msgpack())
    if kind == "mutated":
        return draw(_mutated())
    if kind == "truncated":
        frames = _frames(draw(valid_messages))
        return _cut(frames, draw(st.integers(0, max(0, len(frames[0]) - 1))))
    if kind == "batch":
        parts = draw(st.lists(st.one_of(valid_messages.map(_frames), _mutated()), min_size=2, max_size=4))
        return [f for p in parts for f in p]
    return _frames(draw(valid_messages))
