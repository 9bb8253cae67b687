"""Golden byte vectors of the wire encoding, kept in ``femdem_protocol/vectors/``.

Each vector is a pair ``<name>.json`` (the message described in plain JSON: op, id, fields, arrays as
nested lists, bytes as hex) and ``<name>.bin`` (the encoded multipart message, stored as a msgpack
array of the frames' bytes). The test suite checks that encoding the description gives exactly the
stored bytes and decoding the bytes gives the message, so the encoding stays stable across releases.
Regenerate (only on a deliberate protocol version change) with ``python -m femdem_protocol.golden``.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import msgpack
import numpy as np

from .messages import MESSAGE_TYPES, Error, Job, Message, Result
from .wire import encode

__all__ = ["VECTOR_NAMES", "message_from_description", "load_vector", "write_vectors"]

#: protocol 2.0 (issue 19: typed job options, stacked ``dF`` and ``P``, the result's tangent and runs);
#: the 1.0 vectors (``job_v1`` ...) were retired with it
VECTOR_NAMES = ("job_v2", "result_v2", "error_v2")


def message_from_description(desc: dict[str, Any]) -> Message:
    """Build a message from its JSON description ``{op, id, fields, arrays, bytes_hex}``."""
    kwargs: dict[str, Any] = {"id": desc.get("id", ""), **desc.get("fields", {})}
    for name, value in desc.get("arrays", {}).items():
        kwargs[name] = np.asarray(value, dtype="<f8")
    for name, value in desc.get("bytes_hex", {}).items():
        kwargs[name] = bytes.fromhex(value)
    return MESSAGE_TYPES[desc["op"]](**kwargs)


def load_vector(name: str) -> tuple[dict[str, Any], list[bytes]]:
    """Return ``(description, frames)`` of the golden vector ``name``."""
    base = resources.files("femdem_protocol") / "vectors"
    desc = json.loads((base / f"{name}.json").read_text())
    frames = msgpack.unpackb((base / f"{name}.bin").read_bytes(), raw=False)
    return desc, [bytes(f) for f in frames]


def _descriptions() -> dict[str, dict[str, Any]]:
    return {
        "job_v2": {
            "op": Job.op,
            "id": "drv-1:42",
            "fields": {
                "kind": "dem",
                "run": "demo",
                "gp": 7,
                "step": 3,
                "attempt": 0,
                "timeout_s": 30.0,
                "snapshot_key": "femdem:demo:gp:7:step:2:it1.base",
                "trial_key": "femdem:demo:gp:7:step:3:it0.p1",
                "params": {"dt": 1e-6, "n_steps": 200},
                "tangent": True,
                "mode": "relax",
                "trace": False,
            },
            "arrays": {
                "dF": [[[1.0e-3, 5.0e-4], [0.0, -2.0e-3]], [[1.02e-3, 5.0e-4], [0.0, -2.0e-3]]],
                "substeps_like": [[1.0e-3, 5.0e-4], [0.0, -2.0e-3]],
            },
            "bytes_hex": {"data": "00ff10"},
        },
        "result_v2": {
            "op": Result.op,
            "id": "drv-1:42",
            "fields": {
                "trial_key": "femdem:demo:gp:7:step:3:it0.p1",
                "info": {"n_steps": 200},
                "runs": [{"n_steps": 180}],
                "worker": "w-1",
                "attempt": 0,
            },
            "arrays": {
                "P": [[[1.5e5, 2.0e3], [2.0e3, 9.0e4]], [[1.6e5, 2.0e3], [2.0e3, 9.0e4]]],
                "tangent": [
                    [[[1.0e8, 0.0], [0.0, 2.0e7]], [[0.0, 3.0e7], [3.0e7, 0.0]]],
                    [[[0.0, 3.0e7], [3.0e7, 0.0]], [[2.0e7, 0.0], [0.0, 1.0e8]]],
                ],
            },
        },
        "error_v2": {
            "op": Error.op,
            "id": "drv-1:42",
            "fields": {"code": "version", "message": "protocol major version 3 is not supported"},
        },
    }


def write_vectors(directory: Path | None = None) -> None:
    """(Re)write every golden vector into ``directory`` (default: the package's ``vectors/``)."""
    directory = Path(directory or Path(__file__).parent / "vectors")
    directory.mkdir(parents=True, exist_ok=True)
    for name, desc in _descriptions().items():
        frames = [bytes(f) for f in encode(message_from_description(desc))]
        (directory / f"{name}.json").write_text(json.dumps(desc, indent=2) + "\n")
        (directory / f"{name}.bin").write_bytes(msgpack.packb(frames, use_bin_type=True))


if __name__ == "__main__":
    write_vectors()
