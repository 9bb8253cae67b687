r"""Numerical tangent A = ∂P/∂F of a black-box material by finite differences, in ONE batch call.

The paper's eq. (6) (forward difference, ε = 2e-5):

.. math::
    A_{iJkL} \approx \frac{P_{iJ}(F + \varepsilon\, e_k\otimes e_L) - P_{iJ}(F)}{\varepsilon},

i.e. 1 base + 4 perturbed evaluations per Gauss point in 2D; the central difference
[P(F + ε e_k⊗e_L) − P(F − ε e_k⊗e_L)] / 2ε needs 8 (+ the base for the stress). All 5·n
(or 9·n) evaluations are handed to the wrapped material in a single ``evaluate`` call, each
perturbed evaluation starting from the same committed state as its base point, so a distributed
black box runs them in parallel. Only the base evaluations' trial states are kept.
"""
from __future__ import annotations

import numpy as np

from .base import Material, MaterialResponse, MaterialState

__all__ = ["NumericalTangent", "perturbation_directions"]


def perturbation_directions() -> np.ndarray:
    """The 4 unit two-point tensors e_k ⊗ e_L, shape (4, 2, 2), in the order (k, L) = 00, 01, 10, 11."""
    D = np.zeros((4, 2, 2))
    for m, (k, L) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
        D[m, k, L] = 1.0
    return D


class NumericalTangent:
    """Wrap a material that gives P (and no, or an untrusted, A) with a finite-difference A.

    Parameters
    ----------
    material : Material
        Black box, called with ``tangent=False``.
    epsilon : float
        Perturbation of F (dimensionless), default 2e-5 as in the paper.
    scheme : {"forward", "central"}
        Forward: 5 evaluations per point; central: 9 (1 base + 8).

    Notes
    -----
    ``diagnostics["converged"]`` of the result is False at a point if any of its base or perturbed
    evaluations failed. ``diagnostics["n_evaluations"]`` counts the black-box points of the call.
    """

    def __init__(self, material: Material, epsilon: float = 2e-5, scheme: str = "forward"):
        if scheme not in ("forward", "central"):
            raise ValueError("scheme must be 'forward' or 'central'")
        self.material, self.epsilon, self.scheme = material, float(epsilon), scheme

    def initial_state(self, n_points: int) -> MaterialState:
        return self.material.initial_state(n_points)

    def commit(self, trial_state: MaterialState) -> MaterialState:
        return self.material.commit(trial_state)

    def evaluate(self, F: np.ndarray, state: MaterialState, *, tangent: bool = True) -> MaterialResponse:
        n = F.shape[0]
        if not tangent:
            return self.material.evaluate(F, state, tangent=False)
        eps, D = self.epsilon, perturbation_directions()
        if self.scheme == "forward":
            signs = np.array([1.0])
        else:
            signs = np.array([1.0, -1.0])
        # batch layout: [base (n) | for each sign s, direction m: n points]
        pert = F[None, None] + eps * signs[:, None, None, None, None] * D[None, :, None]  # (s, 4, n, 2, 2)
        F_all = np.concatenate([F[None], pert.reshape(-1, n, 2, 2)]).reshape(-1, 2, 2)
        reps = 1 + 4 * signs.size
        state_all = state.take(np.tile(np.arange(n), reps))
        r = self.material.evaluate(F_all, state_all, tangent=False)
        P_all = r.P.reshape(reps, n, 2, 2)
        P0 = P_all[0]
        Pp = P_all[1:].reshape(signs.size, 4, n, 2, 2)
        if self.scheme == "forward":
            dP = (Pp[0] - P0[None]) / eps  # (4, n, 2, 2): m, n, i, J
        else:
            dP = (Pp[0] - Pp[1]) / (2 * eps)
        A = np.moveaxis(dP, 0, -1).reshape(n, 2, 2, 2, 2)  # m = 2k + L -> (k, L)
        conv = r.converged.reshape(reps, n).all(axis=0)
        diag = {k: v for k, v in r.diagnostics.items() if k != "converged"}
        diag.update({"converged": conv, "n_evaluations": int(F_all.shape[0])})
        return MaterialResponse(P0.copy(), A, r.state.take(np.arange(n)), diag)
