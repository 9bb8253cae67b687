"""A macro boundary-value problem and the driver that runs it step by step."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from femdem_protocol import detmath

from ..materials.base import Material
from .acoustic import acoustic_minimum
from .checkpoint import Checkpoint
from .dynamics import Newmark, lumped_mass
from .mesh import Mesh
from .newton import NewtonSettings, evaluate_material, newton_step
from .results import FE_KEYS, Results, StepRecord
from .stepping import SteppingSettings, load_steps
from .system import DiscreteSystem

__all__ = ["Problem", "run"]


@dataclass
class Problem:
    """Quasi-static, total-Lagrangian, plane-strain problem (SI units).

    Parameters
    ----------
    mesh : Mesh
    material : Material
        Evaluated once per Newton iteration for all Gauss points.
    bcs : list of DisplacementBC
    pressures : list of Pressure
    quadrature_order : int, optional
        2 (2×2, default) or 3 (3×3).
    thickness : float
        m.
    newton : NewtonSettings
    stepping : SteppingSettings
    acoustic : bool
        Compute the acoustic tensor minimum at every Gauss point of every converged step.
    axial_direction : int
        Direction (0 or 1) of ε_axial.
    store_gauss : bool
        Keep per-Gauss-point P, σ, F in every step record.
    """

    mesh: Mesh
    material: Material
    bcs: list = field(default_factory=list)
    pressures: list = field(default_factory=list)
    quadrature_order: int | None = None
    thickness: float = 1.0
    newton: NewtonSettings = field(default_factory=NewtonSettings)
    stepping: SteppingSettings = field(default_factory=SteppingSettings)
    acoustic: bool = False
    axial_direction: int = 1
    store_gauss: bool = True

    def system(self) -> DiscreteSystem:
        return DiscreteSystem(self.mesh, list(self.bcs), list(self.pressures), self.quadrature_order, self.thickness)


def _cauchy(P, F):
    J = F[:, 0, 0] * F[:, 1, 1] - F[:, 0, 1] * F[:, 1, 0]
    return detmath.mm2(P, np.swapaxes(F, 1, 2)) / J[:, None, None], J


def run(
    problem: Problem,
    system: DiscreteSystem | None = None,
    on_step=None,
    *,
    restart: Checkpoint | None = None,
    on_checkpoint=None,
) -> Results:
    """Run the loading program; returns :class:`Results` (also when the run stops early).

    ``on_step(record)`` is called after every converged step (e.g. to write output);
    ``on_checkpoint(checkpoint)`` after it, once the next step size is known. ``restart`` continues
    from a :class:`Checkpoint` and gives bit for bit the steps an uninterrupted run would give
    (for a deterministic material); step numbers continue from the checkpoint's.
    """
    sys_ = system or problem.system()
    mat = problem.material
    n_gp = sys_.geometry.n_points
    dV = sys_.geometry.dV.ravel()
    results = Results()
    det0 = None
    if restart is None:
        state = mat.initial_state(n_gp)
        u = np.zeros(sys_.assembler.n_dof)
        F0 = sys_.F(u)
        r0 = evaluate_material(sys_, mat, F0, state, True)
        if r0.A is None:
            raise ValueError("the material must return A at the initial state")
        if not np.all(r0.converged):
            raise ValueError(f"material not converged at F = I at {int(np.sum(~r0.converged))} Gauss points")
        P_c, A_c = r0.P, r0.A
        if problem.acoustic:
            with sys_.timer("fe_acoustic"):
                det0, th0 = acoustic_minimum(A_c)
            results.reference = {"det_q_min": det0, "theta": th0}
        start, step0 = None, 0
    else:
        state, u, P_c, A_c = restart.state, restart.u.copy(), restart.P, restart.A
        results.reference = dict(restart.reference)
        det0 = results.reference.get("det_q_min")
        start, step0 = (restart.t, restart.dt), restart.step
    node_sets = {k: np.asarray(v) for k, v in problem.mesh.node_sets.items()}
    monitor: dict = {}
    gen = load_steps(problem.stepping, sys_.partition.breakpoints(), start=start, monitor=monitor)
    t_old, t_new = next(gen)
    cuts, last_times = 0, sys_.timer.snapshot()
    failed: list[dict] = []  # the attempts cut before the next converged step, with their reasons
    sticky = False  # the last converged step needed the fallback matrix: start the next one on it
    A_fb = None  # ... and its fallback matrix, for the predictor
    dyn_on = problem.newton.dynamics == "newmark"
    if dyn_on:  # implicit dynamics: lumped mass, velocity and acceleration from rest (not in a Checkpoint)
        geo = sys_.geometry
        m_dof = lumped_mass(geo.N, geo.dV, problem.mesh.cells, problem.mesh.n_nodes, problem.newton.density)
        v_c, a_c, work = np.zeros_like(u), np.zeros_like(u), 0.0
        fi_c = sys_.internal_force(P_c)
    while True:
        dyn = Newmark(m_dof, u, v_c, a_c, (t_new - t_old) * problem.newton.loading_time) if dyn_on else None
        out = newton_step(
            sys_,
            mat,
            u,
            state,
            A_c,
            P_c,
            t_new,
            problem.newton,
            start_on_fallback=sticky,
            A_predictor=A_fb if sticky else None,
            dynamics=dyn,
        )
        if out.converged:
            if dyn_on:
                v_c, a_c = dyn.advance(out.u)
                fi_new = sys_.internal_force(out.response.P)
                work += 0.5 * float(np.dot(fi_c + fi_new, out.u - u))  # ∫ f_int · du (trapezoidal) [J]
                fi_c = fi_new
            resp = out.response
            state = mat.commit(resp.state)
            u, P_c, A_c = out.u, resp.P, out.A_last
            rec = _record(
                problem, sys_, step0 + len(results.steps) + 1, t_new, u, resp, A_c, det0, dV, node_sets, out, cuts
            )
            rec.newton["failed_attempts"] = failed
            if dyn_on:
                ke = dyn.kinetic_energy(v_c)
                rec.newton.update(
                    kinetic_energy=ke, internal_work=work, kinetic_energy_over_work=ke / work if work > 0 else None
                )
            failed = []
            # a step that needed the fallback, or whose tangent lost ellipticity (its corrections are
            # then unreliable: the linearised problem is not elliptic), hands the fallback on
            sticky = out.fallback_at is not None or (problem.newton.fallback and rec.loss_of_ellipticity)
            A_fb = resp.diagnostics.get("A_network") if sticky else None
            sticky = sticky and A_fb is not None
            now = sys_.timer.snapshot()
            rec.timings = {k: now.get(k, 0.0) - last_times.get(k, 0.0) for k in now}
            last_times = now
            results.steps.append(rec)
            cuts = 0
            if on_step is not None:
                on_step(rec)
        else:
            cuts += 1
            failed.append(
                {
                    "t_old": float(t_old),
                    "t_new": float(t_new),
                    "reason": out.reason,
                    "iterations": out.iterations,
                    "residuals": [float(r) for r in out.residuals],
                    "fallback_at": out.fallback_at,
                }
            )
        try:
            t_old, t_new = gen.send(out)
        except StopIteration as stop:
            results.stop = stop.value.to_dict()
            stopped = True
        else:
            stopped = False
        if out.converged and on_checkpoint is not None:
            on_checkpoint(
                Checkpoint(
                    step0 + len(results.steps), monitor["t"], monitor["dt"], u, P_c, A_c, state, results.reference
                )
            )
        if stopped:
            break
    results.timings = sys_.timer.snapshot()
    results.timings["fe_total"] = float(sum(results.timings.get(k, 0.0) for k in FE_KEYS))
    return results


def _record(problem, sys_, step, t, u, resp, A, det0, dV, node_sets, out, cuts) -> StepRecord:
    F = sys_.F(u)
    P = resp.P
    sigma, J = _cauchy(P, F)
    R = sys_.internal_force(P) - sys_.external_force(u, t)
    R2, u2 = R.reshape(-1, 2), u.reshape(-1, 2)
    reactions = {k: R2[v].sum(axis=0) for k, v in node_sets.items()}
    disp = {k: u2[v].mean(axis=0) if v.size else np.zeros(2) for k, v in node_sets.items()}
    Fb = sys_.boundary_average_F(u)
    a = problem.axial_direction
    gauss = {}
    if problem.store_gauss:
        gauss.update(P=P, sigma=sigma, F=F)
        gauss.update(resp.diagnostics.get("gauss_fields") or {})  # per-point material fields (bonds)
    lost = False
    if problem.acoustic:
        with sys_.timer("fe_acoustic"):
            dmin, th = acoustic_minimum(A)
        lost_pts = dmin <= 0
        lost = bool(np.any(lost_pts))
        gauss.update(det_q_min=dmin, theta=th, indicator=dmin / det0, elliptic_lost=lost_pts)
    return StepRecord(
        step=step,
        t=float(t),
        reactions=reactions,
        displacements=disp,
        P_avg=np.einsum("nij,n->ij", P, dV) / dV.sum(),
        sigma_avg=np.einsum("nij,n->ij", sigma, J * dV) / (J * dV).sum(),
        F_bar=Fb,
        eps_axial=float(Fb[a, a] - 1.0),
        eps_vol=float(detmath.det2(Fb) - 1.0),
        gauss=gauss,
        newton={
            "iterations": out.iterations,
            "residuals": out.residuals,
            "energies": out.energies,
            "du_norms": out.du_norms,
            "cuts": cuts,
            "material_calls": out.material_calls,
            "fallback_at": out.fallback_at,
            "material_diagnostics": out.material_diagnostics,
        },
        timings={},
        u=u2.copy(),
        loss_of_ellipticity=lost,
    )
