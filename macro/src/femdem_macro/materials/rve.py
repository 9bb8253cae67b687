r"""The DEM RVE as a macro material: every Gauss point is a periodic disc assembly.

The committed state of a Gauss point is a snapshot *key* in a snapshot store (and the committed
F). ``evaluate`` forms the increment ΔF = F_trial − F_committed of every point and hands the whole
batch to an :class:`RveBackend` (in-process, or the ZeroMQ service of stateless workers), so the
Gauss points run in parallel. The tangent is one of

* ``forward`` — the paper's eq. (6): A_iJkL ≈ [P_iJ(ΔF + ε e_k⊗e_L) − P_iJ(ΔF)] / ε, 1 base + 4
  perturbed runs per point, all from the same committed snapshot;
* ``central`` — [P(ΔF + ε e_k⊗e_L) − P(ΔF − ε e_k⊗e_L)] / 2ε, 1 + 8 runs;
* ``contact-network`` — the affine estimate the RVE computes from its contacts in the base run
  (one run per point).

Only the base run writes its snapshot (the trial key); perturbed runs return P only. A trial key
is promoted to committed by :meth:`RveMaterial.commit`, i.e. only when the macro step converges.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .base import MaterialResponse, MaterialState
from .numerical_tangent import perturbation_directions

__all__ = ["RveRequest", "RveReply", "RveBackend", "RveMaterial", "iteration_requests", "broken_bond_fraction"]


@dataclass(frozen=True)
class RveRequest:
    """One RVE run: load ``in_key``, apply ``dF`` (2, 2), store the result under ``out_key`` (or not).

    ``substeps_like``: for a perturbed run, the base run's ΔF (2, 2): the RVE loads in as many
    sub-steps as the base run does (otherwise ε can add a sub-step and a jump / ε to the tangent).
    """

    gp: int
    in_key: str
    dF: np.ndarray
    out_key: str | None
    tangent: bool = False
    substeps_like: np.ndarray | None = None


@dataclass
class RveReply:
    """Result of one RVE run: P (2, 2) [Pa], the key actually written, convergence and diagnostics."""

    P: np.ndarray
    out_key: str | None
    converged: bool
    tangent: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)


class RveBackend(Protocol):
    """Runs a batch of RVE requests (in order) and reports where the time went."""

    def run(self, requests: list[RveRequest]) -> list[RveReply]: ...

    def commit(self, step: int, keys: dict[int, str]) -> None: ...


def iteration_requests(in_keys: list[str], dF: np.ndarray, out_keys: list[str], *, signs=(1.0,),
                       epsilon: float = 2e-5, network_tangent: bool = False) -> list[RveRequest]:
    """The RVE runs of one Newton iteration, in the order :meth:`RveMaterial.evaluate` reads them:
    per Gauss point g a base run of ``dF[g]`` from ``in_keys[g]`` storing ``out_keys[g]`` (with the
    contact-network tangent if ``network_tangent``), then for each sign s and each perturbation
    direction m (:func:`~.numerical_tangent.perturbation_directions`) the run of ``dF[g] + s ε D_m``,
    loaded in the base run's sub-steps and storing nothing (``signs`` ``()``: no perturbed runs)."""
    D = perturbation_directions()
    n = len(in_keys)
    reqs = [RveRequest(g, in_keys[g], dF[g].copy(), out_keys[g], network_tangent) for g in range(n)]
    for s in signs:
        for m in range(4):
            reqs += [RveRequest(g, in_keys[g], dF[g] + s * epsilon * D[m], None, substeps_like=dF[g].copy())
                     for g in range(n)]
    return reqs


def _digest(in_key: str, dF: np.ndarray) -> str:
    """16 hex digits of SHA-256 over the input key and the exact bytes of ΔF."""
    h = hashlib.sha256(in_key.encode())
    h.update(np.ascontiguousarray(dF, dtype="<f8").tobytes())
    return h.hexdigest()[:16]


class RveMaterial:
    """Macro material whose constitutive answer is a DEM RVE per Gauss point.

    Parameters
    ----------
    backend : RveBackend
    initial_keys : list[str]
        Committed snapshot key of every Gauss point before the first step (the prepared RVEs).
    tangent : {"forward", "central", "contact-network"}
    epsilon : float
        Perturbation ε of the numerical tangent [-] (paper: 2e-5).
    key_of : callable (gp, step, digest) -> str
        Name of the trial snapshot of a base run (see :mod:`femdem_protocol.keys`). ``digest`` is a
        hash of the job's input (committed key and ΔF), so trial keys are content-addressed: the same
        job always writes the same key with the same bytes (the DEM is deterministic), which makes
        retries, re-dispatch and a resumed run idempotent, and different jobs never collide.
    """

    def __init__(self, backend: RveBackend, initial_keys: list[str], tangent: str = "forward",
                 epsilon: float = 2e-5, key_of=None, first_step: int = 1, network_tangent: bool = False):
        if tangent not in ("forward", "central", "contact-network"):
            raise ValueError(f"tangent must be 'forward', 'central' or 'contact-network', got {tangent!r}")
        self.backend, self.tangent, self.epsilon = backend, tangent, float(epsilon)
        # also return the contact-network tangent of every base run (diagnostics["A_network"]), for
        # Newton's fallback iteration matrix (NewtonSettings.fallback); costs no extra RVE run
        self.network_tangent = bool(network_tangent)
        self.initial_keys = list(initial_keys)
        self.key_of = key_of or (lambda gp, step, digest: f"trial:{gp}:{step}:{digest}")
        self.step = first_step          # step being solved (committed step + 1)
        self.iteration = 0              # evaluations within the current step
        self.counters = {"rve_jobs": 0, "dem_steps": 0, "dem_s": 0.0, "store_s": 0.0, "transport_s": 0.0,
                         "material_wall_s": 0.0, "dem_cpu_s": 0.0}

    # -- Material interface -------------------------------------------------------------------
    def initial_state(self, n_points: int) -> MaterialState:
        if n_points != len(self.initial_keys):
            raise ValueError(f"{n_points} Gauss points but {len(self.initial_keys)} initial RVE snapshots")
        F = np.broadcast_to(np.eye(2), (n_points, 2, 2)).copy()
        return MaterialState(F, {"key": np.array(self.initial_keys, dtype=object)})

    def commit(self, trial_state: MaterialState) -> MaterialState:
        keys = {g: str(k) for g, k in enumerate(trial_state.fields["key"])}
        self.backend.commit(self.step, keys)
        self.step += 1
        self.iteration = 0
        return MaterialState(trial_state.F.copy(), {"key": trial_state.fields["key"].copy()})

    def evaluate(self, F: np.ndarray, state: MaterialState, *, tangent: bool = True) -> MaterialResponse:
        t0 = time.perf_counter()
        n = F.shape[0]
        dF = F - state.F
        keys = state.fields["key"]
        self.iteration += 1
        eps = self.epsilon
        net = (tangent and self.tangent == "contact-network") or self.network_tangent
        signs: list[float] = []
        if tangent and self.tangent in ("forward", "central"):
            signs = [1.0] if self.tangent == "forward" else [1.0, -1.0]
        in_keys = [str(k) for k in keys]
        out_keys = [self.key_of(g, self.step, _digest(in_keys[g], dF[g])) for g in range(n)]
        reqs = iteration_requests(in_keys, dF, out_keys, signs=signs, epsilon=eps, network_tangent=net)
        replies = self.backend.run(reqs)
        base = replies[:n]
        P = np.array([r.P for r in base])
        conv = np.array([r.converged for r in replies]).reshape(-1, n).all(axis=0)
        A = None
        if tangent:
            if self.tangent == "contact-network":
                A = np.array([r.tangent for r in base])
            else:
                Pp = np.array([r.P for r in replies[n:]]).reshape(len(signs), 4, n, 2, 2)
                dP = (Pp[0] - P[None]) / eps if len(signs) == 1 else (Pp[0] - Pp[1]) / (2 * eps)
                A = np.moveaxis(dP, 0, -1).reshape(n, 2, 2, 2, 2)
        trial = MaterialState(F.copy(), {"key": np.array([r.out_key for r in base], dtype=object)})
        wall = time.perf_counter() - t0
        c = self.counters
        c["rve_jobs"] += len(reqs)
        c["dem_steps"] += int(sum(r.info.get("steps", 0) for r in replies))
        c["dem_s"] += float(sum(r.info.get("time_s", 0.0) for r in replies))
        c["store_s"] += float(sum(r.info.get("store_s", 0.0) for r in replies))
        # CPU time of the DEM calls (the workers report it; not inflated by a busy machine)
        c["dem_cpu_s"] += float(sum(r.info.get("dem_cpu_s", 0.0) for r in replies))
        c["material_wall_s"] += wall
        diag = {
            "converged": conv,
            "rve_jobs": len(reqs),
            "dem_steps": np.array([r.info.get("steps", 0) for r in base]),
            "unbalanced": np.array([r.info.get("unbalanced", np.nan) for r in base]),
            "n_contacts": np.array([r.info.get("n_contacts", -1) for r in base]),
            "wall_time": wall,
        }
        if self.network_tangent and all(r.tangent is not None for r in base):
            diag["A_network"] = np.array([r.tangent for r in base])
        bonds = _bond_fields(base)
        if bonds:
            diag["gauss_fields"] = bonds
        return MaterialResponse(P, A, trial, diag)


def _bond_fields(base: list[RveReply]) -> dict[str, np.ndarray]:
    """Per Gauss point ``bonds_initial``, ``bonds_intact`` (n,) and ``broken_bond_fraction``
    = 1 − intact / initial (0 where the RVE had no bonds), from the base runs' diagnostics;
    empty when bonds are off (the replies carry no counts)."""
    if not base or any("bonds_initial" not in r.info for r in base):
        return {}
    initial = np.array([int(r.info["bonds_initial"]) for r in base])
    intact = np.array([int(r.info["bonds_intact"]) for r in base])
    return {"bonds_initial": initial, "bonds_intact": intact,
            "broken_bond_fraction": broken_bond_fraction(initial, intact)}


def broken_bond_fraction(initial: np.ndarray, intact: np.ndarray) -> np.ndarray:
    """1 − intact / initial per Gauss point [-] (0 where the RVE had no bonds)."""
    return np.where(initial > 0, 1.0 - intact / np.maximum(initial, 1), 0.0)
