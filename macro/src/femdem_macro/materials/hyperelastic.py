"""Hyperelastic materials in plane strain (F_33 = 1) with exact tangents.

Lamé parameters λ, μ in Pa. ``A[n,i,J,k,L] = ∂P_iJ/∂F_kL``.
"""

from __future__ import annotations

import numpy as np

from .base import MaterialResponse, MaterialState, identity_F

__all__ = ["ElasticBase", "StVenantKirchhoff", "NeoHookeCompressible", "LinearElasticSmallStrain", "lame"]

_I = np.eye(2)


def lame(E: float, nu: float) -> tuple[float, float]:
    """Lamé parameters (λ, μ) in Pa from Young's modulus E (Pa) and Poisson's ratio ν."""
    return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))


class ElasticBase:
    """Path-independent material: the state only records F. Subclasses define :meth:`stress`."""

    def initial_state(self, n_points: int) -> MaterialState:
        return MaterialState(identity_F(n_points))

    def commit(self, trial_state: MaterialState) -> MaterialState:
        return trial_state

    def stress(self, F: np.ndarray, tangent: bool) -> tuple[np.ndarray, np.ndarray | None]:
        raise NotImplementedError

    def evaluate(self, F: np.ndarray, state: MaterialState, *, tangent: bool = True) -> MaterialResponse:
        P, A = self.stress(F, tangent)
        return MaterialResponse(P, A, MaterialState(F.copy()), {"converged": np.ones(F.shape[0], dtype=bool)})


class StVenantKirchhoff(ElasticBase):
    r"""St. Venant–Kirchhoff material.

    .. math::
        E = \tfrac12 (F^T F - I),\quad \psi = \tfrac{\lambda}{2} (\mathrm{tr} E)^2 + \mu E:E,\quad
        S = \lambda\,\mathrm{tr}E\, I + 2\mu E,\quad P = F S,

        A_{iJkL} = \delta_{ik} S_{JL} + \lambda F_{iJ} F_{kL} + \mu (F_{iL} F_{kJ} + F_{kM}F_{iM}\delta_{JL}).

    In plane strain E_33 = 0, so the 2D expressions are exact.
    """

    def __init__(self, lmbda: float, mu: float):
        self.lmbda, self.mu = float(lmbda), float(mu)

    def stress(self, F, tangent):
        lm, mu = self.lmbda, self.mu
        C = np.einsum("nkI,nkJ->nIJ", F, F)
        E = 0.5 * (C - _I)
        trE = E[:, 0, 0] + E[:, 1, 1]
        S = lm * trE[:, None, None] * _I + 2 * mu * E
        P = F @ S
        if not tangent:
            return P, None
        A = (
            np.einsum("ik,nJL->niJkL", _I, S)
            + lm * np.einsum("niJ,nkL->niJkL", F, F)
            + mu * np.einsum("niL,nkJ->niJkL", F, F)
            + mu * np.einsum("nkM,niM,JL->niJkL", F, F, _I)
        )
        return P, A


class NeoHookeCompressible(ElasticBase):
    r"""Compressible neo-Hookean material (Bonet & Wood), plane strain.

    .. math::
        \psi = \tfrac{\mu}{2}(\mathrm{tr}\,C - 3) - \mu \ln J + \tfrac{\lambda}{2} (\ln J)^2,

        P = \mu (F - F^{-T}) + \lambda \ln J\, F^{-T},

        A_{iJkL} = \mu\, \delta_{ik}\delta_{JL} + (\mu - \lambda \ln J)\, F^{-1}_{Li} F^{-1}_{Jk}
                   + \lambda\, F^{-1}_{Ji} F^{-1}_{Lk},

    with J = det F of the 2×2 in-plane F (F_33 = 1). Cauchy σ = P F^T / J.
    """

    def __init__(self, lmbda: float, mu: float):
        self.lmbda, self.mu = float(lmbda), float(mu)

    def stress(self, F, tangent):
        lm, mu = self.lmbda, self.mu
        J = F[:, 0, 0] * F[:, 1, 1] - F[:, 0, 1] * F[:, 1, 0]
        if np.any(J <= 0):
            raise FloatingPointError("NeoHookeCompressible: det F <= 0")
        Fi = np.linalg.inv(F)  # Fi[n, J, i] = F^-1_Ji
        FiT = np.swapaxes(Fi, 1, 2)
        lnJ = np.log(J)[:, None, None]
        P = mu * (F - FiT) + lm * lnJ * FiT
        if not tangent:
            return P, None
        A = (
            mu * np.einsum("ik,JL->iJkL", _I, _I)[None]
            + (mu - lm * lnJ[..., None, None]) * np.einsum("nLi,nJk->niJkL", Fi, Fi)
            + lm * np.einsum("nJi,nLk->niJkL", Fi, Fi)
        )
        return P, A


class LinearElasticSmallStrain(ElasticBase):
    r"""Linear elastic, small strain ("small-strain-like" test material, linear in F).

    .. math::
        \varepsilon = \mathrm{sym}(F - I),\quad P = \lambda\,\mathrm{tr}\varepsilon\, I + 2\mu\varepsilon,\quad
        A_{iJkL} = \lambda\delta_{iJ}\delta_{kL} + \mu(\delta_{ik}\delta_{JL} + \delta_{iL}\delta_{Jk}).

    The residual is then linear in the displacements (Newton converges in one iteration), which makes
    patch tests and mesh-convergence studies against linear elasticity exact.
    """

    def __init__(self, lmbda: float, mu: float):
        self.lmbda, self.mu = float(lmbda), float(mu)
        self._A = lmbda * np.einsum("iJ,kL->iJkL", _I, _I) + mu * (
            np.einsum("ik,JL->iJkL", _I, _I) + np.einsum("iL,Jk->iJkL", _I, _I)
        )

    def stress(self, F, tangent):
        H = F - _I
        eps = 0.5 * (H + np.swapaxes(H, 1, 2))
        tr = eps[:, 0, 0] + eps[:, 1, 1]
        P = self.lmbda * tr[:, None, None] * _I + 2 * self.mu * eps
        A = np.broadcast_to(self._A, (F.shape[0], 2, 2, 2, 2)).copy() if tangent else None
        return P, A
