r"""Keep Gauss points that share one history on one deformation: a penalty on the iteration matrix.

With :class:`~femdem_macro.materials.shared_history.SharedHistory` the Gauss points of a homogeneous
test (the smooth biaxial quarter) share one RVE evaluation, so their stresses are bit-equal and the
residual has no component that could tell their deformations apart. Past the peak the tangent
stiffness K is singular, or nearly, in a localization mode (the acoustic tensor has lost
ellipticity); a correction K⁻¹ r then turns the round-off of the assembled residual (~10⁻¹⁶ of the
force scale) into a large move along that mode: measured on the 2 × 2 Q8 quarter with 400-disc
RVEs, the Gauss points' F spread from 10⁻¹⁴ to 9·10⁻³ in one predictor at 2.8 % axial strain, the
shared groups split and the quarter localized on numerical noise, which the perfect structure does
not call for.

The fix is the standard way of staying on the fundamental path of a perfect structure: the
iteration matrix of a step becomes

    K_ff + s G_fᵀ G_f,        the right-hand side  −R_f − s G_fᵀ G u,

where G u stacks, for every Gauss point that shares its representative's history, the difference
of their deformation gradients, F_i(u) − F_rep(u) (4 rows each, linear in u), and s is K's scale
(mean |diag K_ff| over mean |diag G_fᵀG_f|). On corrections that keep each group on one F
(G du = 0) the matrix is K's, so Newton's homogeneous corrections and its convergence test (on the
plain residual R_f) are unchanged; a correction that would part a group meets a stiffness of the
order of K's instead of a near-zero one, so round-off stays round-off, and any parting already in u
is pulled back. Points that share nothing (a heterogeneous problem: the frictional quarter) add no
rows: there the matrix is K's, bit for bit.

Units: G in 1/m (dF per m of displacement), s in N·m (so s GᵀG is in N/m like K).
"""

from __future__ import annotations

import numpy as np

from .linsolve import dense_solve

__all__ = ["GroupConstraint", "gradient_operator", "STIFFER"]

#: s over K's scale. The shared stress does not respond to a parting of a group, K's material part
#: does (and is indefinite past the peak): in that mode the iteration's error goes as
#: (K + s GᵀG)⁻¹ K_material, which contracts only where the penalty dominates K
STIFFER = 1.0e4


def gradient_operator(system) -> np.ndarray:
    """B (n_gp·4, n_dof): F(u) − I = (B u) reshaped to (n_gp, 2, 2), for the FE interpolation of
    ``system`` (exact: F is affine in the nodal displacements), 1/m."""
    n = system.assembler.n_dof
    F0 = system.F(np.zeros(n)).reshape(-1)
    B = np.empty((F0.size, n))
    e = np.zeros(n)
    for j in range(n):
        e[j] = 1.0
        B[:, j] = system.F(e).reshape(-1) - F0
        e[j] = 0.0
    return B


class GroupConstraint:
    """The penalty s GᵀG of one step for the groups ``rep`` (module docstring).

    Parameters
    ----------
    system : DiscreteSystem
    B : (n_gp·4, n_dof) its :func:`gradient_operator`
    rep : (n_gp,) int, each Gauss point's representative (itself when it shares nothing)
    """

    def __init__(self, system, B: np.ndarray, rep: np.ndarray):
        rep = np.asarray(rep, dtype=np.int64)
        members = np.flatnonzero(rep != np.arange(rep.size))
        rows = [B[4 * i + c] - B[4 * rep[i] + c] for i in members for c in range(4)]
        G = np.array(rows) if rows else np.zeros((0, B.shape[1]))
        part = system.partition
        self.G, self.Gf = G, np.ascontiguousarray(G[:, part.free])
        self.free = part.free
        self.scale = 0.0
        # GᵀG by einsum (its own loops; `@` calls BLAS, whose bits differ per CPU)
        self.GtG_ff = np.einsum("mi,mj->ij", self.Gf, self.Gf)

    @property
    def active(self) -> bool:
        """Whether any Gauss point shares its history with another."""
        return self.G.shape[0] > 0

    def matrix_ff(self, Kff) -> np.ndarray:
        """s G_fᵀG_f (n_free, n_free) dense, N/m; sets s from the diagonal of ``Kff`` (CSR)."""
        dK = np.abs(np.asarray(Kff.diagonal()))
        dG = np.abs(np.diag(self.GtG_ff))
        self.scale = STIFFER * float(np.mean(dK)) / float(np.mean(dG[dG > 0])) if np.any(dG > 0) else 0.0
        return self.scale * self.GtG_ff

    def force(self, u: np.ndarray) -> np.ndarray:
        """s G_fᵀ (G u) on the free dofs (n_free,), N: the pull back of any parting already in u."""
        if not self.active or self.scale == 0.0:
            return np.zeros(self.free.size)
        return self.scale * np.einsum("mi,m->i", self.Gf, np.einsum("mj,j->m", self.G, u))

    def consistent_move(self, u: np.ndarray) -> np.ndarray:
        """The free-dof move d (n_free,) that brings the groups of ``u`` back onto one F each and
        moves nothing else: the least-norm solution of G_f d = −G u (by G_fᵀG_f + δ I, δ = 10⁻¹²
        of its largest diagonal entry), m. The trust region shortens a correction towards it, not
        towards zero: halving the free part of a step whose prescribed part stays whole would part
        the groups (the interior nodes no longer follow the platen)."""
        if not self.active:
            return np.zeros(self.free.size)
        M = self.GtG_ff + 1e-12 * float(np.max(np.diag(self.GtG_ff))) * np.eye(self.free.size)
        return dense_solve(M, -np.einsum("mi,m->i", self.Gf, np.einsum("mj,j->m", self.G, u)))

    def spread(self, u: np.ndarray) -> float:
        """max |F_i − F_rep| over the groups' members at the displacements u (dimensionless)."""
        return float(np.max(np.abs(np.einsum("mj,j->m", self.G, u)))) if self.active else 0.0
