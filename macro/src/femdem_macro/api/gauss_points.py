"""A run's mesh and the reference coordinates of its Gauss points, for the Gauss-point tables and
the mesh of the API.

A finished run writes them in ``results.json`` (``mesh.gauss_points``); a running one has only
``progress.json``, so they are computed here from the run's scene, the way the driver does
(:func:`femdem_macro.scene_problem.build_mesh`, the element's quadrature rule of
:func:`~femdem_macro.scene_problem.quadrature_order`, :class:`~femdem_macro.fe.kinematics.GaussGeometry`),
in the same order as the fields: cell by cell, the rule's points within a cell.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from femdem_protocol.scene import SceneLimits

__all__ = ["SceneMesh", "scene_gauss_points", "scene_mesh"]


@dataclass(frozen=True)
class SceneMesh:
    """The mesh a two-scale scene builds: ``nodes`` (n_nodes, 2) m, ``cells`` (n_el, n_en) node
    indices (corners counter-clockwise, then midside nodes), ``element`` the scene's
    ``macro.element``, ``X`` (n_gp, 2) the Gauss points' reference coordinates, m."""

    nodes: np.ndarray
    cells: np.ndarray
    element: str
    X: np.ndarray


_CACHE: dict[tuple[str, str], SceneMesh | None] = {}
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 16


def _compute(scene: dict[str, Any], inputs_dir: Path, max_bytes: int, limits: SceneLimits) -> SceneMesh | None:
    from femdem_protocol.scene import parse_scene

    from ..fe.element_quad import element_by_name
    from ..fe.kinematics import GaussGeometry
    from ..scene_problem import build_mesh, quadrature_order
    from .uploads import scene_with_run_inputs

    if scene.get("kind", "two-scale") != "two-scale":
        return None
    parsed = parse_scene(scene_with_run_inputs(scene, inputs_dir, max_bytes), limits=limits)
    mesh = build_mesh(parsed)  # type: ignore[arg-type]
    element, _ = element_by_name(mesh.cell_type)
    order = quadrature_order(parsed)  # type: ignore[arg-type]
    geometry = GaussGeometry.build(mesh, element.quadrature(order or element.default_order))
    X = np.ascontiguousarray(geometry.X.reshape(-1, 2))
    return SceneMesh(np.asarray(mesh.points, dtype=float), np.asarray(mesh.cells), parsed.macro.element, X)  # type: ignore[union-attr]


def scene_gauss_points(
    run_id: str, scene_hash: str, scene: dict[str, Any], inputs_dir: Path, max_bytes: int, limits: SceneLimits
) -> np.ndarray | None:
    """The ``(n_gp, 2)`` reference coordinates of the Gauss points of a two-scale scene, m.

    None for a scene without Gauss points (a pure-DEM scene) or one whose mesh cannot be built
    any more (e.g. its input file was removed). ``inputs_dir`` holds the run's copies of the files
    the scene names, ``max_bytes`` and ``limits`` are the API's. Computed once per run (the last 16
    runs are kept).
    """
    mesh = scene_mesh(run_id, scene_hash, scene, inputs_dir, max_bytes, limits)
    return mesh.X if mesh is not None else None


def scene_mesh(
    run_id: str, scene_hash: str, scene: dict[str, Any], inputs_dir: Path, max_bytes: int, limits: SceneLimits
) -> SceneMesh | None:
    """The mesh of a two-scale scene (:class:`SceneMesh`), as :func:`scene_gauss_points` builds it:
    None when there is none or it cannot be built; cached per run."""
    key = (run_id, scene_hash)
    with _CACHE_LOCK:
        if key in _CACHE:
            return _CACHE[key]
    try:
        mesh = _compute(scene, inputs_dir, max_bytes, limits)
    except Exception:  # noqa: BLE001 - the coordinates are an addition to the table, never its failure
        mesh = None
    with _CACHE_LOCK:
        while len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = mesh
    return mesh
