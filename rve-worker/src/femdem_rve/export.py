"""The discs of an RVE snapshot, a scene's prepared RVE or specimen, or a packing file, as a
:class:`~femdem_protocol.packing_model.Packing` for ``femdem export``.

A snapshot's centres are ``x = h s`` (the VTU writer's positions, reduced coordinates in [0, 1)),
its masses per metre thickness are kept (LAMMPS' per-atom density); a bounded specimen has no cell.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from femdem_protocol.packing_files import read_packing
from femdem_protocol.packing_model import Packing
from femdem_protocol.scene import DemScene, load_scene

from .packing import disc_masses
from .snapshot import MAGIC, decode
from .state import RveState

__all__ = ["packing_of_state", "packing_of_source", "SourceError"]


class SourceError(ValueError):
    """A ``femdem export`` source that cannot be read (the message says why, not a traceback)."""


def packing_of_state(state: RveState) -> Packing:
    """The periodic packing of an RVE state: ``x = (h s)`` [m], radii, cell h, masses [kg/m]."""
    x = (state.h @ state.s.T).T
    return Packing(x, state.radius.copy(), state.h.copy(), mass=state.mass.copy())


def _scene_packing(path: Path, seed_offset: int) -> tuple[Packing, str]:
    scene = load_scene(path)  # SceneError: the caller reports it
    if isinstance(scene, DemScene) and scene.loading.type == "uniaxial-platen":
        from .runs.specimen import specimen_from_scene

        sp = specimen_from_scene(scene, seed_offset=seed_offset)
        mass, _ = disc_masses(sp.radius, float(scene.material.density), str(scene.material.mass_model))
        return Packing(sp.x.copy(), sp.radius.copy(), None, mass=mass), f"the specimen of {path}"
    from .from_scene import prepare_from_scene

    state, prov = prepare_from_scene(scene, seed_offset=seed_offset, base_dir=path.parent)
    return packing_of_state(state), f"the prepared RVE of {path} (seed {prov['seed']}, {prov['n_grains']} discs)"


def packing_of_source(path: Path, seed_offset: int = 0) -> tuple[Packing, str]:
    """The packing of ``path`` and a description: an RVE snapshot (``FDRV`` file: ``rve-initial.snapshot``,
    a run store's ``objects/`` file), a scene (``.toml``: its RVE prepared, or its specimen for a
    uniaxial-platen scene) or a packing file (CSV, LAMMPS data, YADE text). SourceError if none."""
    try:
        blob = path.read_bytes()
    except OSError as exc:
        raise SourceError(f"cannot read {str(path)!r}: {exc.strerror}") from None
    if blob[: len(MAGIC)] == MAGIC:
        try:
            return packing_of_state(decode(blob)), f"the snapshot {path}"
        except Exception as exc:  # noqa: BLE001 - a damaged snapshot: any decoding error
            raise SourceError(f"{str(path)!r} is a damaged snapshot: {exc}") from None
    if path.suffix.lower() == ".toml":
        return _scene_packing(path, seed_offset)
    try:
        return read_packing(blob, periodic=False), f"the packing file {path}"
    except ValueError as exc:
        raise SourceError(
            f"{str(path)!r} is neither an RVE snapshot, a scene (.toml) nor a packing file: {exc}"
        ) from None


def same_discs(a: Packing, b: Packing) -> bool:
    """Positions, radii and cell of ``a`` and ``b`` equal bit for bit."""
    cells = (a.h is None and b.h is None) or (
        a.h is not None and b.h is not None and np.asarray(a.h).tobytes() == np.asarray(b.h).tobytes()
    )
    return cells and a.x.tobytes() == b.x.tobytes() and a.radius.tobytes() == b.radius.tobytes()
