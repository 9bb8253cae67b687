"""Shared builders for the macro tests."""
from __future__ import annotations

import numpy as np

from femdem_macro.fe import DisplacementBC, Mesh, quad4_to_quad8, rectangle

LAMBDA, MU = 1.5e6, 1.0e6  # Pa


def distorted_mesh(element: str, n: int = 3, amplitude: float = 0.12, seed: int = 1) -> Mesh:
    """Unit square, n×n elements, interior corner nodes moved randomly; Q8 edges stay straight."""
    q4 = rectangle(1.0, 1.0, n, n, "quad4")
    pts = q4.points.copy()
    inner = np.flatnonzero((pts[:, 0] > 1e-9) & (pts[:, 0] < 1 - 1e-9) & (pts[:, 1] > 1e-9) & (pts[:, 1] < 1 - 1e-9))
    rng = np.random.default_rng(seed)
    pts[inner] += amplitude / n * rng.uniform(-1, 1, (inner.size, 2))
    cells = q4.cells
    if element == "quad8":
        pts, cells = quad4_to_quad8(pts, cells)
    mesh = Mesh(pts, cells, element)
    tol = 1e-9
    mesh.add_set("boundary", lambda X: (X[:, 0] < tol) | (X[:, 0] > 1 - tol) | (X[:, 1] < tol) | (X[:, 1] > 1 - tol))
    return mesh


def affine_bcs(nodes, H_of_t, c=None):
    """Prescribe u = H(t)·X (+ c) on ``nodes`` through callable BC values."""
    c = np.zeros(2) if c is None else np.asarray(c)

    def comp(i):
        return lambda t, X: X @ H_of_t(t)[i] + t * c[i]

    return [DisplacementBC(nodes, 0, comp(0)), DisplacementBC(nodes, 1, comp(1))]



def convergence_rates(residuals):
    r = np.asarray(residuals, dtype=float)
    return np.log(r[2:] / r[1:-1]) / np.log(r[1:-1] / r[:-2])


def fd_tangent(material, F, state, h=1e-6):
    """Central difference of P, independent of the materials' own tangents."""
    A = np.zeros(F.shape + (2, 2))
    for k in range(2):
        for L in range(2):
            E = np.zeros((2, 2))
            E[k, L] = h
            Pp = material.evaluate(F + E, state, tangent=False).P
            Pm = material.evaluate(F - E, state, tangent=False).P
            A[..., k, L] = (Pp - Pm) / (2 * h)
    return A
