"""What a run would refuse, found before anything is written: the files a scene names and its mesh's faces.

``femdem run`` calls :func:`preflight` before it creates the results folder, so a missing mesh,
a packing that is not a packing or a boundary condition on a face the mesh lacks exits 2 naming
the field instead of failing a run that has already written its manifest.
"""

from __future__ import annotations

from pathlib import Path

from femdem_protocol.input_files import resolve_local
from femdem_protocol.packing_csv import parse_packing_csv
from femdem_protocol.scene import FieldError, SceneError

from .scene_problem import build_conditions, build_mesh

__all__ = ["preflight"]


def preflight(scene, base_dir: Path) -> list[FieldError]:
    """The scene's problems that validation alone cannot see (an empty list: none).

    Checks the packing file (regular, within the size limit, a valid CSV packing) and, for a
    two-scale scene, builds the mesh (a file mesh is read) and its boundary conditions.
    """
    problems: list[FieldError] = []
    packing = scene.material.preparation.packing_file
    if packing is not None:
        field = "material.preparation.packing_file"
        try:
            parse_packing_csv(resolve_local(packing, field, base_dir).read_bytes())
        except SceneError as exc:
            problems += exc.errors
        except ValueError as exc:
            problems.append(FieldError(field, str(exc)))
    if scene.kind == "two-scale":
        try:
            build_conditions(scene, build_mesh(scene, base_dir))
        except SceneError as exc:
            problems += exc.errors
        except ValueError as exc:  # "macro.displacements.0.face: mesh has no face 'x' ..."
            head, sep, tail = str(exc).partition(": ")
            problems.append(FieldError(head, tail) if sep and " " not in head else FieldError("", str(exc)))
    return problems
