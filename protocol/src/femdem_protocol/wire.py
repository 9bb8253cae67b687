"""Encoding of protocol messages as ZeroMQ multipart frames (no pickle).

Frame 0 is a msgpack map, the header::

    {"op": "job", "v": [2, 0], "id": "<request id>",
     "f": {<scalar, map and list fields>},
     "a": {<array field>: ["<f8", [k, 2, 2], <frame index>]},
     "b": {<bytes field>: <frame index>}}

followed by one raw little-endian float64 frame per array field and one frame per bytes field, in
field order. :func:`decode` validates everything at the edge and raises :class:`ProtocolError`
(or its subclass :class:`VersionMismatch`) with a message naming the offending field and its path
(``ProtocolError.path``, e.g. ``f.handback[2]``). Every decode function is total: for any sequence of
frames (any bytes, any msgpack structure, any frame count) it returns a message or raises
:class:`ProtocolError`, never another exception (the property tested by
``tests/service/test_wire_fuzz.py``). Field types come from the annotations of
:mod:`femdem_protocol.messages` (list elements and map keys included) and value bounds from their
``metadata`` (``finite``, ``gt``, ``ge``, ``in`` for a str field's allowed values, ``shape`` and
``rows`` for an array field: ``None`` in ``shape`` is any length within ``rows``).

Batching: several messages may travel in one multipart message, simply concatenated
(:func:`encode_many` / :func:`decode_many`). Every header says how many frames its message has
(``1 + len(a) + len(b)``) and frame indices are relative to the message's own header, so a single
message is a batch of one and the golden encoding of a message does not depend on batching.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import msgpack
import numpy as np

from .messages import MESSAGE_TYPES, PROTOCOL_VERSION, Message

__all__ = [
    "ProtocolError",
    "WireError",
    "VersionMismatch",
    "MAX_MESSAGE_BYTES",
    "MAX_HEADER_BYTES",
    "encode",
    "decode",
    "encode_many",
    "decode_many",
    "peek_header",
    "split_many",
    "build",
    "field",
    "frames_nbytes",
]

#: default limit on the total size of one message (all frames) [bytes]
MAX_MESSAGE_BYTES = 64 * 1024 * 1024
#: limit on the header frame [bytes]
MAX_HEADER_BYTES = 1024 * 1024
_DTYPE = "<f8"
_MAJOR = PROTOCOL_VERSION[0]
_MAX_NDIM = 4


class ProtocolError(ValueError):
    """A message could not be decoded. ``code`` is the :class:`~femdem_protocol.messages.Error` code;
    ``request_id`` the id of the message when the header could be read; ``path`` the offending part
    (``"op"``, ``"f.capacity"``, ``"f.handback[1]"``, ``"a.dF"``, ``"frames"``; ``""`` if none)."""

    def __init__(self, message: str, code: str = "malformed", request_id: str = "", path: str = "") -> None:
        super().__init__(message)
        self.code = code
        self.request_id = request_id
        self.path = path


#: the one typed decode error (an alias: the protocol has always called it ProtocolError)
WireError = ProtocolError


class VersionMismatch(ProtocolError):
    """The peer speaks a different major protocol version."""

    def __init__(self, message: str, request_id: str = "") -> None:
        super().__init__(message, code="version", request_id=request_id)


# --- per-class field specs, derived once from the dataclass annotations -----------------------------

_KIND_OF = {
    "str": "str",
    "int": "int",
    "float": "float",
    "bool": "bool",
    "dict": "map",
    "list": "list",
    "np.ndarray": "array",
    "bytes": "bytes",
}


def _spec_of(cls: type[Message]) -> list[tuple[str, str, bool, bool]]:
    """``[(name, kind, optional, required)]`` for every field except ``id``."""
    spec = []
    for f in dataclasses.fields(cls):
        if f.name == "id":
            continue
        ann = str(f.type).replace(" ", "")
        parts = ann.split("|")
        optional = "None" in parts
        base = next(p for p in parts if p != "None").split("[")[0]
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        spec.append((f.name, _KIND_OF[base], optional, required))
    return spec


def _item_kind(cls: type[Message], name: str) -> str | None:
    """``"str"`` for a ``list[str]`` field (its elements) or a ``dict[str, ...]`` field (its keys)."""
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    ann = str(f.type).replace(" ", "")
    for prefix in ("list[", "dict["):
        if prefix in ann:
            inner = ann.split(prefix, 1)[1].split(",")[0].rstrip("]")
            return inner if inner in ("str", "int", "float") else None
    return None


def _bounds_of(cls: type[Message], name: str) -> dict[str, Any]:
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    return dict(f.metadata)


_SPECS = {op: _spec_of(cls) for op, cls in MESSAGE_TYPES.items()}
#: per op: (scalar/map/list specs, array specs, bytes specs)
_SPLIT = {
    op: (
        [x for x in spec if x[1] not in ("array", "bytes")],
        [x for x in spec if x[1] == "array"],
        [x for x in spec if x[1] == "bytes"],
    )
    for op, spec in _SPECS.items()
}
#: accepted Python types per scalar kind (bool is not an int here, an int is a valid float)


def _default_of(cls: type[Message], name: str) -> Any:
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    return f.default_factory if f.default_factory is not dataclasses.MISSING else (lambda: f.default)


#: per op and scalar field: (kind, optional, required, default factory), for :func:`field`
_SCALAR_BY_NAME = {
    op: {
        name: (kind, optional, required, _default_of(MESSAGE_TYPES[op], name))
        for name, kind, optional, required in spec[0]
    }
    for op, spec in _SPLIT.items()
}
_SCALAR_TYPES = {"str": (str,), "int": (int,), "float": (float, int), "bool": (bool,), "map": (dict,), "list": (list,)}
_INT64 = (-(2**63), 2**63 - 1)


# --- encode -------------------------------------------------------------------------------------------


def encode(msg: Message) -> list[Any]:
    """Encode ``msg`` as a list of frames (bytes / buffers) for ``socket.send_multipart``.

    Arrays are sent as C-contiguous little-endian float64 buffers without a copy when they already
    are; bytes fields are passed through unchanged.
    """
    op = msg.op
    fields: dict[str, Any] = {}
    arrays: dict[str, list] = {}
    blobs: dict[str, int] = {}
    extra: list[Any] = []
    for name, kind, _optional, _required in _SPECS[op]:
        value = getattr(msg, name)
        if kind == "array":
            if value is None:
                continue
            a = np.ascontiguousarray(value, dtype=_DTYPE)
            arrays[name] = [_DTYPE, list(a.shape), len(extra) + 1]
            extra.append(a.data.cast("B") if a.size else b"")
        elif kind == "bytes":
            if value is None:
                continue
            blobs[name] = len(extra) + 1
            extra.append(value)
        else:
            fields[name] = value
    header = {"op": op, "v": list(PROTOCOL_VERSION), "id": msg.id, "f": fields}
    if arrays:
        header["a"] = arrays
    if blobs:
        header["b"] = blobs
    return [msgpack.packb(header, use_bin_type=True), *extra]


# --- decode -------------------------------------------------------------------------------------------


def _buf(frame: Any) -> memoryview:
    """A read-only byte view of a frame (bytes, zmq.Frame or buffer) without copying."""
    if hasattr(frame, "buffer"):
        frame = frame.buffer
    mv = memoryview(frame)
    return mv if mv.format == "B" and mv.ndim == 1 else mv.cast("B")


def _nbytes(frame: Any) -> int:
    """Byte length of one frame."""
    return len(frame) if type(frame) is bytes else _buf(frame).nbytes


def frames_nbytes(frames: Sequence[Any]) -> int:
    """Total number of bytes of a multipart message."""
    return sum(_nbytes(f) for f in frames)


def peek_header(frames: Sequence[Any], max_bytes: int = MAX_MESSAGE_BYTES) -> dict[str, Any]:
    """Read and validate only the envelope of a message (op, version, id, frame count and size).

    Returns the header map. Raises :class:`ProtocolError` / :class:`VersionMismatch`.
    """
    if not frames:
        raise ProtocolError("empty message: no header frame")
    _check_size(frames_nbytes(frames), max_bytes)
    return _envelope(frames[0])


def _check_size(nbytes: int, max_bytes: int, request_id: str = "") -> None:
    """Raise ``oversized`` if a message of ``nbytes`` exceeds ``max_bytes``."""
    if nbytes > max_bytes:
        raise ProtocolError(
            f"message of {nbytes} bytes exceeds the limit of {max_bytes} bytes", code="oversized", request_id=request_id
        )


def _envelope(head: Any) -> dict[str, Any]:
    """The header map of header frame ``head`` with its envelope checked (size, msgpack map, id,
    version, op)."""
    header = _header_map(head)
    rid = header.setdefault("id", "")  # absent: "" (so header["id"] is always a str after this)
    if type(rid) is not str:
        raise ProtocolError(f"header field 'id' must be str, got {type(rid).__name__}", path="id")
    _check_version(header.get("v"), rid)
    op = header.get("op")
    if type(op) is not str:  # checked before the lookup: a list or a map is not hashable
        raise ProtocolError("header field 'op' missing or not a str", request_id=rid, path="op")
    if op not in MESSAGE_TYPES:
        raise ProtocolError(f"unknown op {op!r:.80}", code="unknown_op", request_id=rid, path="op")
    _check_section_maps(header, op, rid)
    return header


def _header_map(head: Any) -> dict[str, Any]:
    """The msgpack map of header frame ``head`` (at most ``MAX_HEADER_BYTES``), unchecked inside."""
    if type(head) is not bytes:
        head = _buf(head)
    if len(head) > MAX_HEADER_BYTES:
        raise ProtocolError(f"header of {len(head)} bytes exceeds {MAX_HEADER_BYTES}", code="oversized")
    try:
        header = msgpack.unpackb(head, raw=False, use_list=True, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise ProtocolError(f"header frame is not valid msgpack: {exc}") from None
    if type(header) is not dict:
        raise ProtocolError(f"header must be a map, got {type(header).__name__}")
    return header


def _check_version(version: Any, rid: str) -> None:
    """Raise unless header field ``v`` is ``[major, minor]`` (ints) with this side's major version."""
    if type(version) is not list or len(version) != 2 or type(version[0]) is not int or type(version[1]) is not int:
        raise ProtocolError(f"header field 'v' must be [major, minor], got {version!r:.80}", request_id=rid, path="v")
    if version[0] != _MAJOR:
        raise VersionMismatch(
            f"protocol major version {version[0]} is not supported (this side speaks "
            f"{PROTOCOL_VERSION[0]}.{PROTOCOL_VERSION[1]})",
            request_id=rid,
        )


def _check_section_maps(header: dict[str, Any], op: str, rid: str) -> None:
    """Raise unless the header's sections ``f``, ``a`` and ``b`` are each absent or a map (nil is neither)."""
    for what in ("f", "a", "b"):
        if what in header and type(header[what]) is not dict:
            raise ProtocolError(
                f"{op}: header field {what!r} must be a map, got {type(header[what]).__name__}",
                request_id=rid,
                path=what,
            )


def _check_array(op: str, name: str, desc: Any, frames: Sequence[Any]) -> None:
    """Raise unless ``desc`` is a valid ``[dtype, shape, frame]`` whose frame has the right length."""
    path = f"a.{name}"
    if not (type(desc) is list and len(desc) == 3):
        raise ProtocolError(f"{op}: array {name!r:.80} descriptor must be [dtype, shape, frame]", path=path)
    dtype, shape, index = desc
    if type(dtype) is not str or dtype != _DTYPE:
        raise ProtocolError(f"{op}: array {name!r:.80} dtype must be {_DTYPE!r}, got {dtype!r:.80}", path=path)
    if type(shape) is not list or len(shape) > _MAX_NDIM:
        raise ProtocolError(
            f"{op}: array {name!r:.80} shape {shape!r:.80} is not a list of <= {_MAX_NDIM} ints >= 0", path=path
        )
    expected = 8
    for n in shape:
        if type(n) is not int or n < 0:
            raise ProtocolError(
                f"{op}: array {name!r:.80} shape {shape!r:.80} is not a list of <= {_MAX_NDIM} ints >= 0", path=path
            )
        expected *= n  # a huge declared shape is a big int that no frame matches, never an allocation
    if type(index) is not int or not 1 <= index < len(frames):
        raise ProtocolError(
            f"{op}: array {name!r:.80} refers to frame {index!r:.80} but the message has "
            f"{len(frames)} frames (truncated?)",
            path=path,
        )
    nbytes = _nbytes(frames[index])
    if nbytes != expected:
        raise ProtocolError(
            f"{op}: array {name!r:.80} of shape {tuple(shape)} needs {expected} bytes, frame {index} has {nbytes}",
            path=path,
        )


def _n_frames(header: dict[str, Any]) -> int:
    """Frames of the message of ``header`` (its envelope checked: ``a`` and ``b`` absent or maps):
    1 + its arrays + its bytes fields."""
    return 1 + len(header.get("a", ())) + len(header.get("b", ()))


def _check_frames(header: dict[str, Any], frames: Sequence[Any]) -> None:
    """Check the frame structure of a message whose envelope passed :func:`_envelope`: the maps
    ``f``, ``a``, ``b``, the frame count, every array descriptor and byte length, every bytes index."""
    op, rid = header["op"], header.get("id", "")
    used = _n_frames(header)
    if used != len(frames):
        raise ProtocolError(
            f"{op}: header describes {used} frames, message has {len(frames)}", request_id=rid, path="frames"
        )
    if used == 1:
        return
    try:
        for name, desc in header.get("a", {}).items():
            _check_array(op, name, desc, frames)
        for name, index in header.get("b", {}).items():
            if type(index) is not int or not 1 <= index < len(frames):
                raise ProtocolError(
                    f"{op}: bytes field {name!r:.80} refers to missing frame {index!r:.80}", path=f"b.{name}"
                )
    except ProtocolError as exc:
        exc.request_id = rid
        raise


def split_many(
    frames: Sequence[Any], max_bytes: int = MAX_MESSAGE_BYTES
) -> list[tuple[dict[str, Any] | ProtocolError, list[Any]]]:
    """Split a (possibly batched) multipart message and check the envelope and the frame structure
    of every message in it (version, op, id, frame count, array lengths, bytes indices, size),
    without decoding the fields: what a router needs to forward a message it does not interpret.

    Returns ``[(header or ProtocolError, its frames)]``; :func:`build` turns a header and its
    frames into the message, :func:`field` reads one validated field. If a header cannot be read
    the boundaries of the rest are unknown and splitting stops there (that error is the last item).
    """
    out: list[tuple[dict[str, Any] | ProtocolError, list[Any]]] = []
    frames = frames if type(frames) is list else list(frames)
    pos, n = 0, len(frames)
    if n == 0:
        return [(ProtocolError("empty message: no header frame"), [])]
    while pos < n:
        try:
            head = frames[pos]  # peek_header of one frame, without its list and sum (hot path)
            _check_size(_nbytes(head), max_bytes)
            header = _envelope(head)
            count = _n_frames(header)
        except ProtocolError as exc:
            out.append((exc, frames[pos:]))
            return out
        part = frames[pos : pos + count]
        try:
            if count > 1:
                _check_size(frames_nbytes(part), max_bytes, header["id"])
            _check_frames(header, part)
            out.append((header, part))
        except ProtocolError as exc:
            out.append((exc, part))
        pos += count
    return out


def encode_many(msgs: Sequence[Message]) -> list[Any]:
    """Frames of several messages in one multipart message (concatenated encodings)."""
    frames: list[Any] = []
    for msg in msgs:
        frames += encode(msg)
    return frames


def decode_many(
    frames: Sequence[Any], max_bytes: int = MAX_MESSAGE_BYTES
) -> list[tuple[Message | ProtocolError, list[Any]]]:
    """Split a (possibly batched) multipart message and decode every message in it.

    Returns ``[(message or ProtocolError, its frames)]``. A message that fails validation gives a
    :class:`ProtocolError` in its place; if its header cannot be read the boundaries of the rest
    are unknown and decoding stops there (that error is the last item).
    """
    out: list[tuple[Message | ProtocolError, list[Any]]] = []
    for header, part in split_many(frames, max_bytes):
        if isinstance(header, dict):
            try:
                out.append((build(header, part), part))
            except ProtocolError as exc:
                out.append((exc, part))
        else:
            out.append((header, part))
    return out


def decode(frames: Sequence[Any], max_bytes: int = MAX_MESSAGE_BYTES) -> Message:
    """Decode and validate a multipart message into its :class:`Message` subclass.

    Unknown header fields are ignored (a newer minor version may add them); a missing required
    field, a wrong type, a missing/truncated frame, a wrong array byte length, an oversized message,
    an unknown op or a different major version raise :class:`ProtocolError`.
    """
    header = peek_header(frames, max_bytes)
    _check_frames(header, frames)
    return build(header, frames)


def _scalar(op: str, rid: str, name: str, kind: str, optional: bool, value: Any) -> Any:
    """``value`` of scalar field ``name`` checked against its ``kind``, the kind of its elements
    (list) or keys (map) and the bounds in its metadata (:data:`_CHECKS`)."""
    t = type(value)
    if t in _SCALAR_TYPES[kind]:
        if kind == "float":
            value = float(value)  # msgpack ints are < 2**64: always a finite float
        check = _CHECKS[op][name]
        if check is not None and not check(value):
            raise _value_error(op, rid, name, kind, value)
        return value
    if value is None and optional:
        return None
    if value is None:
        raise ProtocolError(f"{op}: field {name!r} must not be null", request_id=rid, path=f"f.{name}")
    raise ProtocolError(f"{op}: field {name!r} must be {kind}, got {t.__name__}", request_id=rid, path=f"f.{name}")


def _value_error(op: str, rid: str, name: str, kind: str, value: Any) -> ProtocolError:
    """The error of a value of the right type that failed its check (bounds or element type)."""
    if kind in ("list", "map"):
        items = value if kind == "list" else list(value)
        k = next(k for k, x in enumerate(items) if type(x) is not str)
        what = "element" if kind == "list" else "key"
        return ProtocolError(
            f"{op}: field {name!r} {what} {k} must be str, got {type(items[k]).__name__}",
            request_id=rid,
            path=f"f.{name}[{k}]",
        )
    bounds = _bounds_of(MESSAGE_TYPES[op], name)
    if kind == "str":
        return ProtocolError(
            f"{op}: field {name!r} = {value!r:.40} must be one of {list(bounds['in'])}",
            request_id=rid,
            path=f"f.{name}",
        )
    want = ", ".join("finite" if k == "finite" else f"{k} {v}" for k, v in bounds.items())
    if kind == "int":
        want = (want + ", " if want else "") + "within int64"
    return ProtocolError(f"{op}: field {name!r} = {value!r:.40} must be {want}", request_id=rid, path=f"f.{name}")


def _make_check(kind: str, item: str | None, bounds: dict[str, Any]):
    """A predicate on a value of the right type, or None if there is nothing more to check."""
    if kind in ("list", "map") and item == "str":
        if kind == "list":
            return lambda v: all(type(x) is str for x in v)
        return lambda v: all(type(x) is str for x in v)  # iterating a dict gives its keys
    if kind == "str" and "in" in bounds:
        allowed = frozenset(bounds["in"])
        return lambda v: v in allowed
    if kind == "int":
        lo, hi = _INT64
        lo = max(lo, bounds.get("ge", lo), bounds["gt"] + 1 if "gt" in bounds else lo)
        hi = min(hi, bounds.get("le", hi))
        return lambda v: lo <= v <= hi
    if kind == "float" and bounds:
        lo, lo_open = (bounds["gt"], True) if "gt" in bounds else (bounds.get("ge", -math.inf), "ge" not in bounds)
        hi, hi_open = bounds.get("le", math.inf), "le" not in bounds
        if bounds.get("finite"):
            lo_open = lo_open or lo == -math.inf
            hi_open = hi_open or hi == math.inf
        # NaN fails every comparison, so a bounded float is never NaN (one fixed lambda per case: hot path)
        if lo_open and hi_open:
            return lambda v: lo < v < hi
        if lo_open:
            return lambda v: lo < v <= hi
        if hi_open:
            return lambda v: lo <= v < hi
        return lambda v: lo <= v <= hi
    return None


#: per op and scalar field: the predicate of :func:`_make_check` (element / key types, int64 range,
#: the bounds in the field's metadata), or None
_CHECKS = {
    op: {
        name: _make_check(kind, _item_kind(MESSAGE_TYPES[op], name), _bounds_of(MESSAGE_TYPES[op], name))
        for name, kind, _o, _r in spec[0]
    }
    for op, spec in _SPLIT.items()
}


def _shape_check(op: str, name: str):
    """A predicate on the decoded shape of array field ``name`` of ``op`` from its ``metadata``
    (``shape``: a tuple with ``None`` for a free length, ``rows``: its (min, max)), or None."""
    bounds = _bounds_of(MESSAGE_TYPES[op], name)
    want = bounds.get("shape")
    if want is None:
        return None
    lo, hi = bounds.get("rows", (0, _INT64[1]))

    def check(shape: list[int]) -> bool:
        return len(shape) == len(want) and all((lo <= n <= hi) if w is None else n == w for n, w in zip(shape, want))

    return check


def _shape_text(op: str, name: str) -> str:
    """The allowed shape of array field ``name`` of ``op``, e.g. ``(k, 2, 2) with 1 <= k <= 9``."""
    bounds = _bounds_of(MESSAGE_TYPES[op], name)
    dims = ", ".join("k" if w is None else str(w) for w in bounds["shape"])
    if "rows" in bounds:
        return f"({dims}) with {bounds['rows'][0]} <= k <= {bounds['rows'][1]}"
    return f"({dims})"


#: per op and array field: the predicate of :func:`_shape_check`, or None
_SHAPES = {op: {name: _shape_check(op, name) for name, _k, _o, _r in spec[1]} for op, spec in _SPLIT.items()}


def field(header: dict[str, Any], name: str) -> Any:
    """The validated value of scalar field ``name`` of a header from :func:`split_many` (its
    default when absent). Raises :class:`ProtocolError` naming the field."""
    op, rid = header["op"], header.get("id", "")
    kind, optional, required, default = _SCALAR_BY_NAME[op][name]
    fields = header.get("f", {})
    if name not in fields:
        if required:
            raise ProtocolError(f"{op}: missing field {name!r}", request_id=rid, path=f"f.{name}")
        return default()
    return _scalar(op, rid, name, kind, optional, fields[name])


def build(header: dict[str, Any], frames: Sequence[Any]) -> Message:
    """The message of a header and frames that passed :func:`split_many` (fields type-checked)."""
    op, rid = header["op"], header.get("id", "")
    fields = header.get("f", {})
    kwargs: dict[str, Any] = {"id": rid}
    scalars, array_specs, blob_specs = _SPLIT[op]
    for name, kind, optional, required in scalars:
        if name in fields:
            kwargs[name] = _scalar(op, rid, name, kind, optional, fields[name])
        elif required:
            raise ProtocolError(f"{op}: missing field {name!r}", request_id=rid)
    arrays = header.get("a")
    blobs = header.get("b")
    for name, _kind, _optional, required in array_specs:
        if arrays and name in arrays:
            kwargs[name] = _array(op, rid, name, arrays[name], frames)
        elif required:
            raise ProtocolError(f"{op}: missing field {name!r}", request_id=rid)
    for name, _kind, _optional, required in blob_specs:
        if blobs and name in blobs:
            f = frames[blobs[name]]
            kwargs[name] = f if type(f) is bytes else bytes(_buf(f))
        elif required:
            raise ProtocolError(f"{op}: missing field {name!r}", request_id=rid)
    return MESSAGE_TYPES[op](**kwargs)


def _array(op: str, rid: str, name: str, desc: list[Any], frames: Sequence[Any]) -> np.ndarray:
    """Array field ``name`` of a checked message: a read-only view of its frame, shaped by the
    ``[dtype, shape, frame]`` descriptor ``desc``, after the field's shape check."""
    _dtype, shape, index = desc
    check = _SHAPES[op][name]
    if check is not None and not check(shape):
        raise ProtocolError(
            f"{op}: array {name!r} of shape {tuple(shape)} must be {_shape_text(op, name)}",
            request_id=rid,
            path=f"a.{name}",
        )
    return np.frombuffer(_buf(frames[index]), dtype=_DTYPE).reshape(shape)
