"""Implicit macro dynamics: a lumped mass and Newmark's average-acceleration update (SI units).

The quasi-static residual R = f_int − f_ext becomes R + M a(u) with the Newmark acceleration
a(u) = (u − u_c − Δt v_c) / (β Δt²) − (1/(2β) − 1) a_c of the committed (u_c, v_c, a_c), and the
iteration matrix K + M / (β Δt²). β = 1/4, γ = 1/2 (average acceleration: unconditionally stable,
no numerical damping). Past an unstable point of a softening test the mass keeps the iteration
matrix positive definite for the modes with |negative stiffness| < M / (β Δt²) and the motion,
not a jump of the iterate, carries the structure to the next equilibrium; the kinetic energy
½ vᵀ M v reports how far a step is from quasi-static.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["lumped_mass", "Newmark"]


def lumped_mass(N: np.ndarray, dV: np.ndarray, cells: np.ndarray, n_nodes: int, rho: float) -> np.ndarray:
    """Diagonal (HRZ) lumped mass per dof, (2 n_nodes,) in kg (per unit thickness when dV is).

    N (n_q, n_en) shape functions at the Gauss points, dV (n_el, n_q) volume weights [m³], rho
    [kg/m³]. Each element's diagonal of the consistent mass ∫ρ N_a² dV is scaled to the element's
    mass (row sums of the Q8 consistent mass are negative at the corners; these are positive).
    """
    diag = rho * np.einsum("qa,eq->ea", N * N, dV)  # (n_el, n_en)
    mass_el = rho * dV.sum(axis=1)  # (n_el,)
    diag *= (mass_el / diag.sum(axis=1))[:, None]
    m_node = np.bincount(cells.ravel(), weights=diag.ravel(), minlength=n_nodes)
    return np.repeat(m_node, 2)


@dataclass
class Newmark:
    """One step's Newmark state: committed u_c, v_c, a_c (dof vectors), physical step dt [s]."""

    m: np.ndarray
    u_c: np.ndarray
    v_c: np.ndarray
    a_c: np.ndarray
    dt: float
    beta: float = 0.25
    gamma: float = 0.5

    @property
    def c0(self) -> float:
        """Mass factor of the iteration matrix, 1 / (β Δt²) [1/s²]."""
        return 1.0 / (self.beta * self.dt * self.dt)

    def acceleration(self, u: np.ndarray) -> np.ndarray:
        return self.c0 * (u - self.u_c - self.dt * self.v_c) - (0.5 / self.beta - 1.0) * self.a_c

    def force(self, u: np.ndarray) -> np.ndarray:
        """Inertia force M a(u) [N]."""
        return self.m * self.acceleration(u)

    def advance(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(v, a) at the converged u."""
        a = self.acceleration(u)
        v = self.v_c + self.dt * ((1.0 - self.gamma) * self.a_c + self.gamma * a)
        return v, a

    def kinetic_energy(self, v: np.ndarray) -> float:
        """½ vᵀ M v [J]."""
        return 0.5 * float(np.sum(self.m * v * v))
