"""Per-step results of a run, serialisable to plain JSON (no pickle)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from femdem_protocol.plain import to_plain

__all__ = ["StepRecord", "Results", "FE_KEYS"]

FE_KEYS = ("fe_kinematics", "fe_assembly", "fe_solve", "fe_acoustic")


@dataclass
class StepRecord:
    """One converged step.

    Attributes
    ----------
    step : int
    t : float
        Pseudo-time (= load factor of the default ramp program).
    reactions : dict[str, ndarray (2,)]
        Σ (f_int − f_ext) over each node set, N (per thickness).
    displacements : dict[str, ndarray (2,)]
        Mean displacement of each node set, m.
    P_avg, sigma_avg, F_bar : ndarray (2, 2)
        Volume average of P over V₀ (Pa), of Cauchy σ over the current volume (Pa), and the
        deformation gradient from the boundary displacements, F̄ = I + (1/V₀)∮u⊗N dS.
    eps_axial, eps_vol : float
        F̄_aa − 1 along the axial direction a, and det F̄ − 1.
    gauss : dict of ndarrays
        ``P``, ``sigma``, ``F`` (n_gp, 2, 2); with the acoustic analysis ``det_q_min``, ``theta``,
        ``indicator`` (min det Q / min det Q at the reference) and ``elliptic_lost`` (n_gp,).
    newton : dict
        ``iterations``, ``residuals``, ``energies``, ``du_norms``; ``cuts`` failed attempts before it.
    timings : dict
        Seconds spent in this step (failed attempts included), per FE category and "material".
    u : ndarray (n_nodes, 2)
        Nodal displacements, m.
    loss_of_ellipticity : bool
        min det Q ≤ 0 at some Gauss point (only with the acoustic analysis).
    """

    step: int
    t: float
    reactions: dict
    displacements: dict
    P_avg: np.ndarray
    sigma_avg: np.ndarray
    F_bar: np.ndarray
    eps_axial: float
    eps_vol: float
    gauss: dict
    newton: dict
    timings: dict
    u: np.ndarray
    loss_of_ellipticity: bool = False

    def to_dict(self) -> dict:
        return to_plain(asdict(self))


@dataclass
class Results:
    """All converged steps, the stop report and the time breakdown of a run."""

    steps: list = field(default_factory=list)
    stop: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    reference: dict = field(default_factory=dict)

    @property
    def completed(self) -> bool:
        return bool(self.stop.get("completed", False))

    def fe_seconds(self) -> float:
        """Total FE work (kinematics, assembly, solve, acoustic tensor), s."""
        return float(sum(self.timings.get(k, 0.0) for k in FE_KEYS))

    def material_seconds(self) -> float:
        return float(self.timings.get("material", 0.0))

    def curve(self, key: str, *index) -> np.ndarray:
        """History of a step attribute, e.g. ``curve("t")``, ``curve("sigma_avg", 1, 1)``,
        ``curve("reactions", "top", 1)``."""
        vals = []
        for s in self.steps:
            v = getattr(s, key) if isinstance(s, StepRecord) else s[key]
            for i in index:
                v = v[i]
            vals.append(v)
        return np.asarray(vals, dtype=float)

    def to_dict(self) -> dict:
        return {
            "steps": [s.to_dict() if isinstance(s, StepRecord) else to_plain(s) for s in self.steps],
            "stop": to_plain(self.stop),
            "timings": to_plain(self.timings),
            "reference": to_plain(self.reference),
            "fe_seconds": self.fe_seconds(),
            "material_seconds": self.material_seconds(),
        }

    def save_json(self, path: str) -> None:
        with open(path, "w") as fh:
            json.dump(self.to_dict(), fh)

    @classmethod
    def from_dict(cls, d: dict) -> Results:
        """Rebuild (steps become plain dicts with list values; ``curve`` works on them)."""
        return cls(steps=list(d["steps"]), stop=d["stop"], timings=d["timings"], reference=d.get("reference", {}))
