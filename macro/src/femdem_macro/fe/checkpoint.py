"""Checkpoints of a macro run: everything needed to continue bit for bit after a converged step.

A checkpoint holds the nodal displacements, the committed material state (F and its fields,
e.g. the RVE snapshot keys), the last converged stress and tangent (the next step's predictor),
the pseudo-time, the next step size and the acoustic reference. It is written as ``.npz``
(numeric arrays, exact float64) with a JSON entry for non-numeric fields, atomically.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from femdem_protocol.run_files import write_bytes_atomic

from ..materials.base import MaterialState

__all__ = ["Checkpoint"]


@dataclass
class Checkpoint:
    """State of a run after converged step ``step`` (pseudo-time ``t``; next step size ``dt``)."""

    step: int
    t: float
    dt: float
    u: np.ndarray
    P: np.ndarray
    A: np.ndarray
    state: MaterialState
    reference: dict = field(default_factory=dict)

    def save(self, path: Path) -> None:
        """Write atomically (temporary file, fsync, rename)."""
        write_bytes_atomic(Path(path), self.to_bytes())

    def to_bytes(self) -> bytes:
        """The ``.npz`` file's bytes (what :meth:`save` writes, :meth:`load` reads)."""
        arrays: dict[str, Any] = {
            "u": self.u,
            "P": self.P,
            "A": self.A,
            "F": self.state.F,
            "scalars": np.array([self.step, self.t, self.dt], dtype=float),
        }
        meta: dict[str, dict[str, list[str]]] = {"fields": {}, "reference": {}}
        for k, v in self.state.fields.items():
            a = np.asarray(v)
            if a.dtype == object or a.dtype.kind in "US":
                meta["fields"][k] = [str(x) for x in a.tolist()]
            else:
                arrays[f"field_{k}"] = a
        for k, v in self.reference.items():
            arrays[f"ref_{k}"] = np.asarray(v)
        buf = io.BytesIO()
        np.savez(buf, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8), **arrays)
        return buf.getvalue()

    @classmethod
    def load(cls, path: Path) -> Checkpoint:
        with np.load(Path(path), allow_pickle=False) as z:
            meta = json.loads(bytes(z["meta"]).decode())
            step, t, dt = z["scalars"]
            fields = {k[len("field_") :]: z[k].copy() for k in z.files if k.startswith("field_")}
            fields.update({k: np.array(v, dtype=object) for k, v in meta["fields"].items()})
            ref = {k[len("ref_") :]: z[k].copy() for k in z.files if k.startswith("ref_")}
            return cls(
                int(step),
                float(t),
                float(dt),
                z["u"].copy(),
                z["P"].copy(),
                z["A"].copy(),
                MaterialState(z["F"].copy(), fields),
                ref,
            )
