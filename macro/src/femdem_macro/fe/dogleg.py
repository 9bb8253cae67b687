r"""Powell's dogleg trust region on a Broyden model of the residual (the hybrid method of MINPACK).

Solving R(u) = 0 for the free displacements when R is expensive (one RVE run per Gauss point per
evaluation) and its Jacobian is known only at the start of a step attempt (the perturbation
tangent, 5 RVE runs per point) and not everywhere trustworthy (past the peak the discrete problem is
indefinite in a softening mode): the model

    R(u + d) ≈ R(u) + J d,       J = K₀ + Σᵢ uᵢ sᵢᵀ   (K₀ the step's tangent, good-Broyden updates)

is minimised in ‖R + J d‖ over ‖d‖ ≤ Δ by the dogleg path (Newton step −J⁻¹R when it fits, else
the Cauchy point along −JᵀR, else the segment between them that meets the boundary). A trial is
*accepted* only if it lowers ‖R‖ by at least 10⁻⁴ of what the model predicted; the radius Δ
halves after a poor prediction (ratio ρ < 0.25) and grows to 2‖d‖ after a good one (ρ > 0.75).
Every trial, accepted or not, updates J with its secant pair (d, ΔR): a rejected trial teaches the
model the direction it got wrong instead of being thrown away. Unlike Newton with a fixed
correction length, an iterate never lands where the model is off by more than its own prediction,
so the oscillations of Newton on an indefinite matrix (‖R‖ up 20× in one iteration past the peak)
do not happen; unlike a line search along the Newton direction, a short step bends towards steepest
descent of ½‖R‖², which lowers ‖R‖ whenever J is right.

Pure functions and one small class, all in the free dofs; vectors in m (d) and N (R); J in N/m.
Sums by :func:`~.linsolve.dot` (fixed order: the same bits on every CPU).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp  # type: ignore[import-untyped]  # scipy ships no type information

from .linsolve import BandLU, dense_solve, dot, norm

__all__ = ["SecantModel", "dogleg", "ACCEPT", "ratio_and_radius"]

#: a trial is accepted when ‖R‖² falls by at least this fraction of the model's predicted fall
ACCEPT = 1.0e-4


class SecantModel:
    """J = K₀ + Σ uᵢ sᵢᵀ on the factorised K₀ (its CSR matrix ``K0`` and LU ``lu``).

    :meth:`solve` gives J⁻¹ b (Woodbury identity), :meth:`matvec` J d, :meth:`rmatvec` Jᵀ r,
    :meth:`update` the good-Broyden update for any secant pair (s, y): J₊ = J + (y − J s) sᵀ/(sᵀs).
    """

    def __init__(self, K0: sp.csr_matrix, lu: BandLU):
        self.K0, self.lu = sp.csr_matrix(K0), lu
        self.u: list[np.ndarray] = []  # the update vectors uᵢ (N/m · m = N per m²·m: y − J s over sᵀs)
        self.z: list[np.ndarray] = []  # K₀⁻¹ uᵢ
        self.v: list[np.ndarray] = []  # sᵢ

    def _woodbury(self, x: np.ndarray) -> np.ndarray:
        if not self.z:
            return x
        Z, V = np.column_stack(self.z), np.column_stack(self.v)
        # einsum and dense_solve, not @ / numpy.linalg.solve (BLAS / LAPACK bits differ per CPU)
        y = dense_solve(np.eye(len(self.z)) + np.einsum("ni,nj->ij", V, Z), np.einsum("ni,n->i", V, x))
        return x - np.einsum("ni,i->n", Z, y)

    def solve(self, b: np.ndarray) -> np.ndarray:
        """J⁻¹ b."""
        return self._woodbury(self.lu.solve(b))

    def matvec(self, d: np.ndarray) -> np.ndarray:
        """J d."""
        out = self.K0 @ d  # sparse CSR product: scipy's own loop, no BLAS
        for u, s in zip(self.u, self.v):
            out = out + dot(s, d) * u
        return out

    def rmatvec(self, r: np.ndarray) -> np.ndarray:
        """Jᵀ r."""
        out = self.K0.T @ r
        for u, s in zip(self.u, self.v):
            out = out + dot(u, r) * s
        return out

    def update(self, s: np.ndarray, y: np.ndarray) -> None:
        """J₊ s = y, J₊ = J + (y − J s) sᵀ / (sᵀ s); skipped for s = 0 or a non-finite update."""
        ss = dot(s, s)
        if ss <= 0.0:
            return
        u = (y - self.matvec(s)) / ss
        z = self.lu.solve(u)
        if np.all(np.isfinite(u)) and np.all(np.isfinite(z)):
            self.u.append(u)
            self.z.append(z)
            self.v.append(s.copy())

    @property
    def n_updates(self) -> int:
        return len(self.v)


def dogleg(model: SecantModel, R: np.ndarray, radius: float) -> tuple[np.ndarray, float]:
    """The dogleg step d (‖d‖ ≤ ``radius``, m) for the residual R (N) and the model's predicted
    ‖R + J d‖² (N²)."""
    d_newton = model.solve(-R)
    if not np.all(np.isfinite(d_newton)):
        d_newton = np.zeros_like(R)
    if norm(d_newton) <= radius:
        d = d_newton
    else:
        g = -model.rmatvec(R)  # steepest descent of ½‖R + J d‖² at d = 0
        Jg = model.matvec(g)
        gg, JgJg = dot(g, g), dot(Jg, Jg)
        if gg <= 0.0 or JgJg <= 0.0:
            d = d_newton * (radius / max(norm(d_newton), 1e-300))
        else:
            d_cauchy = (gg / JgJg) * g
            nc = norm(d_cauchy)
            if nc >= radius:
                d = (radius / np.sqrt(gg)) * g
            else:
                # d_cauchy + τ (d_newton − d_cauchy) with ‖·‖ = radius, τ in (0, 1]
                w = d_newton - d_cauchy
                a, b, c = dot(w, w), 2.0 * dot(d_cauchy, w), nc * nc - radius * radius
                tau = (-b + np.sqrt(max(b * b - 4.0 * a * c, 0.0))) / (2.0 * a) if a > 0.0 else 0.0
                d = d_cauchy + min(max(tau, 0.0), 1.0) * w
    m = R + model.matvec(d)
    return d, dot(m, m)


def ratio_and_radius(r2_old: float, r2_new: float, r2_model: float, step: float, radius: float) -> tuple[bool, float]:
    """Accept the trial?, and the next radius (m): ρ = actual / predicted fall of ‖R‖²
    (``r2_*`` in N²); accepted when ρ ≥ :data:`ACCEPT`; Δ = ½‖d‖ when ρ < 0.25, max(Δ, 2‖d‖)
    when ρ > 0.75, else unchanged."""
    predicted = r2_old - r2_model
    actual = r2_old - r2_new
    rho = actual / predicted if predicted > 0.0 else (1.0 if actual > 0.0 else -1.0)
    if not np.isfinite(rho):
        rho = -1.0
    if rho < 0.25:
        radius = 0.5 * step
    elif rho > 0.75:
        radius = max(radius, 2.0 * step)
    return rho >= ACCEPT, radius
