r"""Numerical tangent A = ∂P/∂F of a black-box material by finite differences, in ONE batch call.

The paper's eq. (6) (forward difference, ε = 2e-5):

.. math::
    A_{iJkL} \approx \frac{P_{iJ}(F + \varepsilon\, e_k\otimes e_L) - P_{iJ}(F)}{\varepsilon},

i.e. 1 base + 4 perturbed evaluations per Gauss point in 2D; the central difference
[P(F + ε e_k⊗e_L) − P(F − ε e_k⊗e_L)] / 2ε needs 8 (+ the base for the stress).

The one finite difference of the code: :func:`perturbed_stack` builds every point's stack (k, 2, 2)
of the base and its perturbed arguments (k = 1 + 4 forward, 1 + 8 central), :func:`tangent_from_stack`
turns the stack of answers P (k, 2, 2) into A. :class:`NumericalTangent` (any black-box material:
all k·n evaluations in a single ``evaluate`` call, each perturbed evaluation from the same committed
state as its base point, so a distributed black box runs them in parallel; only the base
evaluations' trial states are kept) and the DEM RVE material (one job per Gauss point whose ΔF is
that stack, :mod:`femdem_macro.materials.rve`) both use them.
"""

from __future__ import annotations

import numpy as np

from .base import Material, MaterialResponse, MaterialState

__all__ = [
    "NumericalTangent",
    "perturbation_directions",
    "SCHEMES",
    "stack_size",
    "perturbed_stack",
    "tangent_from_stack",
]

#: the finite-difference schemes and their signs of ε
SCHEMES: dict[str, tuple[float, ...]] = {"forward": (1.0,), "central": (1.0, -1.0)}


def perturbation_directions() -> np.ndarray:
    """The 4 unit two-point tensors e_k ⊗ e_L, shape (4, 2, 2), in the order (k, L) = 00, 01, 10, 11."""
    D = np.zeros((4, 2, 2))
    for m, (k, L) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
        D[m, k, L] = 1.0
    return D


def _signs(scheme: str) -> np.ndarray:
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {sorted(SCHEMES)}, got {scheme!r}")
    return np.array(SCHEMES[scheme])


def stack_size(scheme: str | None) -> int:
    """k, the arguments per point: 1 (``None``: no finite difference), 5 (forward) or 9 (central)."""
    return 1 if scheme is None else 1 + 4 * _signs(scheme).size


def perturbed_stack(X: np.ndarray, epsilon: float, scheme: str | None) -> np.ndarray:
    """Every point's base argument and its perturbed ones, shape (n, k, 2, 2).

    ``X`` (n, 2, 2) is F (or ΔF: the perturbation is the same). Row 0 is ``X``, then for each sign
    s of the scheme (forward: +1; central: +1, -1) and each direction m = 2k + L
    (:func:`perturbation_directions`) the row ``1 + 4 i_s + m`` is ``X + (ε s) e_k ⊗ e_L``.
    ``scheme=None``: the base only (k = 1).
    """
    X = np.asarray(X, dtype=np.float64)
    if scheme is None:
        return X[:, None].copy()
    signs = _signs(scheme)
    n = X.shape[0]
    pert = X[:, None, None] + (epsilon * signs)[None, :, None, None, None] * perturbation_directions()[None, None]
    return np.concatenate([X[:, None], pert.reshape(n, 4 * signs.size, 2, 2)], axis=1)


def tangent_from_stack(P: np.ndarray, epsilon: float, scheme: str) -> np.ndarray:
    """A[n, i, J, k, L] = ∂P_iJ/∂F_kL (n, 2, 2, 2, 2) from the answers P (n, k, 2, 2) to
    :func:`perturbed_stack`: forward [P(X + ε E_kL) − P(X)] / ε, central
    [P(X + ε E_kL) − P(X − ε E_kL)] / 2ε."""
    signs = _signs(scheme)
    n = P.shape[0]
    Pp = P[:, 1:].reshape(n, signs.size, 4, 2, 2)
    if signs.size == 1:
        dP = (Pp[:, 0] - P[:, :1]) / epsilon  # (n, 4, 2, 2): n, m, i, J
    else:
        dP = (Pp[:, 0] - Pp[:, 1]) / (2 * epsilon)
    return np.moveaxis(dP, 1, -1).reshape(n, 2, 2, 2, 2)  # m = 2k + L -> (k, L)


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
        k = stack_size(self.scheme)
        # batch layout: point-major, k arguments per point (base first): perturbed_stack
        F_all = perturbed_stack(F, self.epsilon, self.scheme).reshape(n * k, 2, 2)
        state_all = state.take(np.repeat(np.arange(n), k))
        r = self.material.evaluate(F_all, state_all, tangent=False)
        P_all = r.P.reshape(n, k, 2, 2)
        P0 = P_all[:, 0]
        A = tangent_from_stack(P_all, self.epsilon, self.scheme)
        conv = r.converged.reshape(n, k).all(axis=1)
        diag = {key: v for key, v in r.diagnostics.items() if key != "converged"}
        diag.update({"converged": conv, "n_evaluations": int(F_all.shape[0])})
        return MaterialResponse(P0.copy(), A, r.state.take(np.arange(n) * k), diag)
