"""From a validated two-scale scene to the FE objects: mesh, boundary conditions, settings.

Conventions: scene pressures are positive compressive, like :class:`femdem_macro.fe.Pressure`;
a displacement with ``ramp = false`` is held at its value from t = 0; the load program's
pseudo-time runs from 0 to its last point.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from femdem_protocol.input_files import resolve_local
from femdem_protocol.scene import FieldError, SceneError, TwoScaleScene
from femdem_protocol.scene.macro import AnalyticMaterial, FileMesh

from .fe import DisplacementBC, Mesh, NewtonSettings, Pressure, Program, SteppingSettings, read_mesh, rectangle
from .materials import NeoHookeCompressible, NumericalTangent, StVenantKirchhoff, lame

__all__ = ["build_mesh", "build_conditions", "newton_settings", "stepping_settings", "analytic_material", "CONSTANT"]

CONSTANT = Program((0.0, 1.0), (1.0, 1.0))
_ELEMENT = {"Q4": "quad4", "Q8": "quad8"}


def build_mesh(scene: TwoScaleScene, base_dir: Path = Path(".")) -> Mesh:
    """The scene's mesh; a file mesh's relative path resolves against ``base_dir`` (the scene's folder)."""
    m = scene.macro.mesh
    if isinstance(m, FileMesh):
        path = resolve_local(m.path, "macro.mesh.path", base_dir)
        try:
            mesh = read_mesh(str(path))
        except SystemExit:  # meshio calls sys.exit(1) on a file it cannot read
            raise SceneError(
                [
                    FieldError(
                        "macro.mesh.path", "not a mesh file meshio can read (e.g. Gmsh .msh with quad or quad8 cells)"
                    )
                ]
            ) from None
        except Exception as exc:  # meshio raises many kinds; the message must name the field, not the path
            reason = str(exc).replace(str(path), m.path)
            raise SceneError(
                [FieldError("macro.mesh.path", f"cannot read the mesh: {type(exc).__name__}: {reason[:300]}")]
            ) from None
        want = _ELEMENT[scene.macro.element]
        if mesh.cell_type != want:
            raise ValueError(
                f"macro.element: scene says {scene.macro.element} but {m.path!r} has {mesh.cell_type} cells"
            )
        return mesh
    notch = (m.notch_width, m.notch_depth) if m.notch_depth > 0 else None
    return rectangle(m.width, m.height, m.nx, m.ny, _ELEMENT[scene.macro.element], origin=m.origin, notch=notch)


def _program(scene: TwoScaleScene) -> Program:
    pts = scene.macro.program.points
    return Program(tuple(p[0] for p in pts), tuple(p[1] for p in pts))


def build_conditions(scene: TwoScaleScene, mesh: Mesh) -> tuple[list[DisplacementBC], list[Pressure]]:
    """Dirichlet conditions and pressure loads of the scene, checked against the mesh's face names."""
    prog = _program(scene)
    bcs: list[DisplacementBC] = []
    for i, d in enumerate(scene.macro.displacements):
        if d.face not in mesh.node_sets:
            raise ValueError(
                f"macro.displacements.{i}.face: mesh has no face '{d.face}' (faces: {sorted(mesh.node_sets)})"
            )
        for comp, val in ((0, d.ux), (1, d.uy)):
            if val is not None:
                bcs.append(DisplacementBC(d.face, comp, float(val), program=prog if d.ramp else CONSTANT))
    loads: list[Pressure] = []
    for i, p in enumerate(scene.macro.pressures):
        if p.face not in mesh.edge_sets:
            raise ValueError(f"macro.pressures.{i}.face: mesh has no face '{p.face}' (faces: {sorted(mesh.edge_sets)})")
        loads.append(Pressure(p.face, float(p.pressure), program=prog if p.ramp else CONSTANT, follower=p.follower))
    return bcs, loads


def newton_settings(scene: TwoScaleScene) -> NewtonSettings:
    """Newton settings: the scene's norm and tolerance, iterations, line search, modified Newton."""
    s = scene.solver.macro
    kw: dict[str, Any] = {
        "residual": {"criteria": ("residual",), "rtol": s.tolerance},
        "energy": {"criteria": ("energy",), "etol": s.tolerance},
        "displacement": {"criteria": ("displacement",), "utol": s.tolerance},
        "increment": {"criteria": ("increment",), "itol": s.tolerance},
    }[s.norm]
    return NewtonSettings(
        max_iter=s.max_iterations,
        line_search=s.line_search,
        modified=s.modified_newton,
        tangent_update=s.tangent_update,
        fallback=s.fallback_tangent,
        secant=s.secant,
        refresh_on_stall=s.refresh_tangent_on_stall,
        dogleg=s.dogleg,
        arc_length=s.path_following == "arc-length",
        max_dF=s.max_trial_strain,
        dynamics=s.dynamics,
        density=s.density,
        loading_time=s.loading_time,
        **kw,
    )


def stepping_settings(scene: TwoScaleScene) -> SteppingSettings:
    """Adaptive stepping over the load program's pseudo-time."""
    s = scene.solver.macro
    t_end = scene.macro.program.points[-1][0]
    return SteppingSettings(
        t_end=t_end,
        dt=s.initial_increment * t_end,
        dt_min=s.min_increment * t_end,
        dt_max=s.max_increment * t_end,
        grow=s.growth,
        cut=s.cut,
        easy_iterations=s.easy_iterations,
    )


def analytic_material(scene: TwoScaleScene):
    """The analytic material of a verification scene, with its exact or a numerical tangent."""
    m = scene.macro.material
    assert isinstance(m, AnalyticMaterial)
    lam, mu = lame(m.E, m.nu)
    mat = NeoHookeCompressible(lam, mu) if m.model == "neo-hookean" else StVenantKirchhoff(lam, mu)
    t = scene.solver.macro.tangent
    if t in ("forward", "central"):
        return NumericalTangent(mat, epsilon=scene.solver.macro.epsilon, scheme=t)
    return mat
