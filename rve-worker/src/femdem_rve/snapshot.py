"""Versioned compact binary snapshot of an :class:`~femdem_rve.state.RveState`. No pickle.

Layout (all little-endian)::

    b"FDRV"            4 bytes magic
    uint16 version     (= 1)
    uint16 flags       bit 0: payload zlib-compressed
    uint32 header_len
    header             msgpack map {"arrays": [[name, dtype, shape], ...],
                                    "scalars": {...}, "extra": {...}}
    payload            concatenated raw C-order array bytes in header order

Arrays absent from a run (bonds or moments off) are absent from the snapshot.
The round trip is bit-exact.
"""

from __future__ import annotations

import struct
import zlib
from typing import Any

import msgpack
import numpy as np

from .state import ARRAY_FIELDS, OPTIONAL_FIELDS, SCALAR_FIELDS, RveState

__all__ = ["encode", "decode", "MAGIC", "VERSION"]

MAGIC = b"FDRV"
VERSION = 1
_HDR = struct.Struct("<4sHHI")


def encode(state: RveState, compress: bool = True, level: int = 6) -> bytes:
    """Serialize ``state`` to bytes (zlib-compressed payload when ``compress``)."""
    meta = []
    chunks = []
    for name in ARRAY_FIELDS + OPTIONAL_FIELDS:
        a = getattr(state, name)
        if a is None:
            continue
        a = np.ascontiguousarray(a)
        le = a.astype(a.dtype.newbyteorder("<"), copy=False)
        meta.append([name, le.dtype.str, list(a.shape)])
        chunks.append(le.tobytes())
    scalars = {k: getattr(state, k) for k in SCALAR_FIELDS}
    scalars = {k: (float(v) if isinstance(v, float) else v) for k, v in scalars.items()}
    header = msgpack.packb({"arrays": meta, "scalars": scalars, "extra": state.extra}, use_bin_type=True)
    payload = b"".join(chunks)
    flags = 0
    if compress:
        payload = zlib.compress(payload, level)
        flags |= 1
    return _HDR.pack(MAGIC, VERSION, flags, len(header)) + header + payload


def decode(blob: bytes) -> RveState:
    """Inverse of :func:`encode`; raises ValueError on a bad magic or version."""
    if len(blob) < _HDR.size:
        raise ValueError("snapshot too short")
    magic, version, flags, hlen = _HDR.unpack_from(blob, 0)
    if magic != MAGIC:
        raise ValueError("not a femdem RVE snapshot (bad magic)")
    if version != VERSION:
        raise ValueError(f"snapshot version {version} not supported (expected {VERSION})")
    off = _HDR.size
    header = msgpack.unpackb(blob[off : off + hlen], raw=False)
    payload = blob[off + hlen :]
    if flags & 1:
        payload = zlib.decompress(payload)
    kw: dict[str, Any] = {}
    pos = 0
    for name, dtype, shape in header["arrays"]:
        dt = np.dtype(dtype)
        count = int(np.prod(shape)) if shape else 1
        nbytes = count * dt.itemsize
        a = np.frombuffer(payload, dtype=dt, count=count, offset=pos).reshape(shape)
        kw[name] = a.astype(dt.newbyteorder("="), copy=True)
        pos += nbytes
    if pos != len(payload):
        raise ValueError("snapshot payload size does not match its header")
    for name in OPTIONAL_FIELDS:
        kw.setdefault(name, None)
    kw.update(header["scalars"])
    kw["extra"] = header.get("extra", {})
    return RveState(**kw)
