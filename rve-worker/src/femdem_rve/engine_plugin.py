"""The in-process RVE engine: :class:`~femdem_protocol.rve_engine.RveEngine` implemented on femdem_rve.

Registered as ``dem`` in the entry-point group ``femdem.rve_engines`` (rve-worker/pyproject.toml),
where ``femdem_macro`` finds it at run time (:func:`femdem_protocol.rve_engine.load_engine`)
without importing this package. A job runs through the same :func:`femdem_rve.job.run_stack` as
on a service worker (``femdem_rve.worker.kinds.run_dem``), so both answer with the same Result.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from femdem_protocol.messages import Job, Result
from femdem_protocol.plain import to_plain
from femdem_protocol.rve_engine import PreparedRve, RveCancelled

from .engine import StepsCancelled
from .from_scene import params_from_dict, params_from_scene, params_to_dict, prepare_from_scene
from .job import run_stack
from .snapshot import decode, encode
from .state import RveState
from .worker.kinds import ParamsCache

__all__ = ["DemEngine", "ENGINE"]


class DemEngine:
    """The periodic DEM RVE as an :class:`~femdem_protocol.rve_engine.RveEngine` (see there)."""

    name = "dem"

    def __init__(self) -> None:
        self._params = ParamsCache()

    def params(self, scene: Any) -> dict[str, Any]:
        """The scene's :class:`~femdem_rve.params.DemParams` as a plain dict."""
        return params_to_dict(params_from_scene(scene))

    def prepare(self, scene: Any, *, seed_offset: int = 0, base_dir: Path | None = None) -> PreparedRve:
        """The scene's RVE prepared with seed ``material.seed + seed_offset``."""
        state, provenance = prepare_from_scene(scene, seed_offset=seed_offset, base_dir=base_dir)
        return PreparedRve(encode(state), np.asarray(state.sigma), provenance)

    def load(self, snapshot: bytes) -> RveState:
        """The decoded snapshot (runs never modify it)."""
        return decode(snapshot)

    def run(
        self, job: Job, state: RveState, *, should_stop: Callable[[], bool] | None = None
    ) -> tuple[Result, bytes | None]:
        """The job's k runs on ``state``: its Result and the base run's new snapshot (None without
        a ``trial_key``). ``info`` is the base run's diagnostics, ``runs`` the perturbed runs'."""
        params = self._params.get(job.params, params_from_dict)
        store = job.trial_key is not None
        if job.dF is None:
            raise ValueError(f"job {job.id}: no dF, nothing to run")
        try:
            out = run_stack(
                state,
                job.dF,
                params,
                mode=job.mode,
                tangent=job.tangent,
                substeps_like=job.substeps_like,
                snapshot_out=store,
                should_stop=should_stop,
            )
        except StepsCancelled as exc:
            raise RveCancelled(str(exc)) from None
        result = Result(
            id=job.id,
            P=out.P,
            tangent=out.tangent,
            trial_key=job.trial_key,
            info=to_plain(out.info, unknown="str"),
            runs=to_plain(out.runs, unknown="str"),
            attempt=job.attempt,
        )
        if not store:
            return result, None
        assert isinstance(out.snapshot, bytes)  # snapshot_out=True: the encoded bytes, not deferred
        return result, bytes(out.snapshot)

    def write_vtk(self, snapshot: bytes, folder: Path, tag: str) -> tuple[Path, Path]:
        """Discs and contacts of ``snapshot`` as ``folder/discs-{tag}.vtu``, ``folder/contacts-{tag}.vtu``."""
        # imported here: the VTU writers need meshio, the optional `runs` extra that a worker lacks
        from .runs.vtk import write_rve_vtk

        return write_rve_vtk(decode(snapshot), Path(folder), tag)


#: the engine object of the entry point ``dem``
ENGINE = DemEngine()
