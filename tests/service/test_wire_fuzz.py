"""Property: every decode path of the wire protocol is total.

For any sequence of frames (random bytes, random msgpack structures, headers with mutated fields,
truncated or extra frames, huge declared shapes, wrong dtypes) ``split_many``, ``field``,
``build``, ``decode_many`` and ``decode`` return a message or raise :class:`ProtocolError`, never
another exception. The socket-level counterpart (a real broker, worker and client under the same
inputs) is ``test_socket_fuzz.py``.
"""
from __future__ import annotations

import msgpack
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from femdem_protocol.messages import MESSAGE_TYPES, Disconnect, Job, Ready, Result
from femdem_protocol.wire import (ProtocolError, WireError, _SCALAR_BY_NAME, build, decode, decode_many,
                                  encode, encode_many, field, split_many)

from wire_strategies import frame_lists

FUZZ = settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _every_path(frames: list[bytes]) -> int:
    """Run every decode path over ``frames``; return how many messages decoded."""
    ok = 0
    for header, part in split_many(frames):
        if isinstance(header, ProtocolError):
            assert isinstance(header.code, str) and isinstance(header.request_id, str)
            continue
        for name in _SCALAR_BY_NAME[header["op"]]:
            try:
                field(header, name)
            except ProtocolError:
                pass
        try:
            build(header, part)
            ok += 1
        except ProtocolError:
            pass
    for msg, _ in decode_many(frames):
        assert isinstance(msg, (ProtocolError, *MESSAGE_TYPES.values()))
    try:
        decode(frames)
    except ProtocolError:
        pass
    return ok


@FUZZ
@given(frame_lists())
def test_decode_is_total(frames):
    _every_path(frames)


def test_known_fatal_inputs_are_typed_errors():
    """The inputs of issue 20 that stopped the broker: each is one ProtocolError naming its path."""
    base = {"v": [2, 0], "id": "x"}
    cases = {
        "op a list": ({**base, "op": [1]}, "op"),
        "op a map": ({**base, "op": {"a": 1}}, "op"),
        "f nil in a result": ({**base, "op": "result", "f": None}, "f"),
        "f nil in a ready": ({**base, "op": "ready", "f": None}, "f"),
        "a nil, b set": ({**base, "op": "result", "a": None, "b": {"data": 1}}, "a"),
        "handback holds a list": ({**base, "op": "disconnect", "f": {"handback": [["x"]]}}, "f.handback[0]"),
        "kinds holds an int": ({**base, "op": "ready", "f": {"kinds": ["dem", 3]}}, "f.kinds[1]"),
        "params with an int key": ({**base, "op": "job", "f": {"params": {1: 2}}}, None),
        "capacity 0": ({**base, "op": "ready", "f": {"capacity": 0}}, "f.capacity"),
        "timeout nan": ({**base, "op": "job", "f": {"timeout_s": float("nan")}}, "f.timeout_s"),
        "timeout inf": ({**base, "op": "job", "f": {"timeout_s": float("inf")}}, "f.timeout_s"),
        "gp beyond int64": ({**base, "op": "job", "f": {"gp": 2 ** 64 - 1}}, "f.gp"),
    }
    for what, (header, path) in cases.items():
        raw = msgpack.packb(header, use_bin_type=True, strict_types=False)
        frames = [raw, b""] if header.get("b") else [raw]
        try:
            msg = decode(frames)
        except WireError as exc:
            assert path is None or exc.path == path, (what, exc.path, str(exc))
        else:
            raise AssertionError(f"{what}: decoded to {msg!r}")
    # an int map key fails in msgpack itself (strict_map_key): still a ProtocolError, no path needed


@FUZZ
@given(st.lists(st.sampled_from(["job", "result", "ready", "disconnect"]), min_size=1, max_size=4),
       st.data())
def test_valid_batches_still_decode(ops, data):
    """The totality checks refuse nothing valid: random valid messages round-trip in one batch."""
    msgs = []
    for op in ops:
        text = data.draw(st.text(max_size=20))
        n = data.draw(st.integers(0, 2 ** 63 - 1))
        if op == "job":
            msgs.append(Job(id=text or "j", run=text, gp=n, timeout_s=data.draw(
                st.floats(min_value=1e-9, max_value=1e300)), params={text: n},
                dF=np.eye(2)[None] * data.draw(st.floats(allow_nan=False, allow_infinity=False))))
        elif op == "result":
            msgs.append(Result(id=text, P=np.zeros((1, 2, 2)), info={"n": n}, attempt=n))
        elif op == "ready":
            msgs.append(Ready(worker=text, capacity=max(1, n), threads=1, kinds=[text]))
        else:
            msgs.append(Disconnect(reason=text, handback=[text, "x"]))
    out = decode_many([bytes(f) for f in encode_many(msgs)])
    assert [m for m, _ in out] == msgs


def test_encoding_of_a_sample_is_unchanged():
    """A job with a metadata-bounded field encodes as before (golden vectors are checked in test_wire)."""
    frames = [bytes(f) for f in encode(Job(id="a", timeout_s=5.0, attempt=2))]
    assert msgpack.unpackb(frames[0])["f"]["timeout_s"] == 5.0
