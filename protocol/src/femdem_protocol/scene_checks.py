"""The checks of a scene's files that validation alone cannot make, shared by ``femdem validate``,
``femdem run`` and the REST API's submit.

:func:`file_checks` reads what this package can read: the packing file (it must exist, parse in
one of the packing formats of :mod:`femdem_protocol.packing_files` and have a periodic cell) and
the mesh file's existence. It also reports the scene fields the packing overrides (notes, not
errors: a packing file *is* the RVE's discs, so ``material.n_grains`` and the sieve fields are
not used; an error would make the user copy the file's disc count into a field the run ignores).

:func:`scene_checks` adds the checks other packages register in the entry-point group
``femdem.scene_checks`` (femdem-macro: the mesh file's element type and named faces,
:func:`femdem_macro.preflight.mesh_problems`), each a function ``(scene, base_dir) ->
list[FieldError]``, so that ``femdem validate`` finds what ``femdem run`` would refuse.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib.metadata import entry_points
from pathlib import Path

from .input_files import resolve_local
from .packing_files import Packing, read_packing
from .scene import FieldError, SceneError

__all__ = ["SCENE_CHECKS_GROUP", "file_checks", "scene_checks", "packing_notes", "grains_label"]

SCENE_CHECKS_GROUP = "femdem.scene_checks"
"""Entry-point group of the file checks other packages add to :func:`scene_checks`."""

PACKING_FIELD = "material.preparation.packing_file"

Resolver = Callable[[str, str], Path]


def packing_notes(scene, p: Packing) -> list[FieldError]:
    """The scene's fields that packing ``p`` overrides, one note each (an empty list: none)."""
    mat = scene.material
    notes = []
    lo, hi = p.diameter_range()
    if mat.n_grains is not None and mat.n_grains != p.n:
        notes.append(
            FieldError(
                "material.n_grains", f"overridden: the packing file holds {p.n} discs (the scene says {mat.n_grains})"
            )
        )
    if mat.cell_size is not None:
        notes.append(FieldError("material.cell_size", "overridden: the packing file's cell is used"))
    given = mat.model_fields_set
    for field, value, size in (("d_min", mat.d_min, lo), ("d_max", mat.d_max, hi)):
        if field in given and value != size:
            notes.append(
                FieldError(
                    f"material.{field}", f"overridden: the packing file's discs are {lo:g} to {hi:g} m in diameter"
                )
            )
    if "sieve" in given:
        notes.append(FieldError("material.sieve", "not used: the packing file gives the diameters"))
    if "solid_fraction_initial" in mat.preparation.model_fields_set:
        notes.append(
            FieldError(
                "material.preparation.solid_fraction_initial",
                "not used: the packing file's discs are compacted as placed",
            )
        )
    return notes


def grains_label(scene) -> str:
    """What the RVE preparation starts from, for a log line: ``'400 grains'`` or the packing file."""
    packing = scene.material.preparation.packing_file
    if packing is not None:
        return f"the discs of packing file {packing!r}"
    n = scene.material.n_grains
    return f"{n} grains" if n is not None else f"a {scene.material.cell_size:g} m cell"


def _local(base_dir: Path) -> Resolver:
    return lambda name, field: resolve_local(name, field, base_dir)


def file_checks(scene, base_dir: Path, resolve: Resolver | None = None) -> tuple[list[FieldError], list[FieldError]]:
    """``(errors, notes)`` of the scene's files: the packing read and compared with the scene, the
    mesh file found. ``resolve(name, field)`` finds a file (default: relative to ``base_dir``, the
    scene file's folder; the REST API passes its upload folders); it raises SceneError naming the field."""
    resolve = resolve or _local(base_dir)
    errors: list[FieldError] = []
    notes: list[FieldError] = []
    name = scene.material.preparation.packing_file
    if name is not None:
        try:
            p = read_packing(resolve(name, PACKING_FIELD).read_bytes())
            notes += packing_notes(scene, p)
        except SceneError as exc:
            errors += exc.errors
        except ValueError as exc:
            errors.append(FieldError(PACKING_FIELD, str(exc)))
        except OSError as exc:
            errors.append(FieldError(PACKING_FIELD, f"the file cannot be read ({exc.strerror})"))
    mesh_path = getattr(getattr(getattr(scene, "macro", None), "mesh", None), "path", None)
    if isinstance(mesh_path, str):
        try:
            resolve(mesh_path, "macro.mesh.path")
        except SceneError as exc:
            errors += exc.errors
    return errors, notes


def scene_checks(scene, base_dir: Path) -> tuple[list[FieldError], list[FieldError]]:
    """:func:`file_checks` and every installed ``femdem.scene_checks`` check; ``(errors, notes)``,
    an error reported once."""
    errors, notes = file_checks(scene, base_dir)
    for ep in entry_points(group=SCENE_CHECKS_GROUP):
        for e in ep.load()(scene, Path(base_dir)):
            if e not in errors:
                errors.append(e)
    return errors, notes
