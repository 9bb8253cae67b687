"""Dead loads in the reference configuration: tractions on edges, point forces on nodes, a body force.

Each load is a fixed nodal force vector f_k (built once) times its load factor λ_k(t), so
f_ext(t) = Σ_k λ_k(t) f_k and no load stiffness arises. The vectors are pure functions of arrays:
:func:`traction_vector`, :func:`point_vector`, :func:`body_vector`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .boundary import BodyForce, PointLoad, Program, Traction, resolve_edges, resolve_nodes
from .element_quad import element_by_name
from .kinematics import GaussGeometry
from .mesh import Mesh
from .quadrature import gauss_line

__all__ = ["DeadLoads", "traction_vector", "point_vector", "body_vector", "DEAD_LOADS"]

#: the load types :class:`DeadLoads` takes
DEAD_LOADS = (Traction, PointLoad, BodyForce)


def traction_vector(
    X: np.ndarray, edges: np.ndarray, N: np.ndarray, dN: np.ndarray, w: np.ndarray, t: np.ndarray
) -> np.ndarray:
    r"""Nodal forces of a reference traction on edges, shape (n_nodes, 2), N.

    .. math:: f_{ai} = \sum_e \sum_q w_q N_a(\xi_q) \, t_i(X_{eq}) \, |\partial X / \partial \xi|_{eq}

    Parameters
    ----------
    X : (n_nodes, 2) reference coordinates, m; edges : (n_e, n_b) edge nodes in edge order;
    N, dN : (n_q, n_b) edge shape functions and their ξ-derivatives at the points; w : (n_q,) weights
    times the thickness, m; t : (2,) a constant traction, or (n_e, n_q, 2) its values at the points, Pa.
    """
    tang = np.einsum("qb,ebj->eqj", dN, X[edges])  # dX/dξ, m
    dS = np.sqrt(np.einsum("eqj,eqj->eq", tang, tang)) * w  # m²
    tq = np.broadcast_to(t, dS.shape + (2,))
    fe = np.einsum("qa,eq,eqi->eai", N, dS, tq)  # (e, a, i) ∫ N_a t_i dS
    f = np.zeros((X.shape[0], 2))
    for i in range(2):
        f[:, i] = np.bincount(edges.ravel(), weights=fe[:, :, i].ravel(), minlength=X.shape[0])
    return f


def point_vector(n_nodes: int, nodes: np.ndarray, force: np.ndarray) -> np.ndarray:
    """Nodal forces (n_nodes, 2), N: ``force`` (2,) shared equally by ``nodes`` (a node listed twice
    takes two shares)."""
    f = np.zeros((n_nodes, 2))
    np.add.at(f, nodes, force / nodes.size)
    return f


def body_vector(N: np.ndarray, dV: np.ndarray, cells: np.ndarray, n_nodes: int, b: np.ndarray) -> np.ndarray:
    r"""Nodal forces of a constant body force, shape (n_nodes, 2), N: f_ai = b_i Σ_e Σ_q N_a(ξ_q) dV_eq.

    N (n_q, n_en) shape functions at the Gauss points, dV (n_el, n_q) volume weights [m³],
    cells (n_el, n_en), b (2,) [N/m³]. The same rule as the stiffness: exact for straight-sided T3/T6
    (1- and 3-point rules, N of degree ≤ 2) and for parallelogram Q4/Q8 with 2×2 points.
    """
    fa = np.einsum("qa,eq->ea", N, dV)  # ∫ N_a dV, m³
    f = np.zeros((n_nodes, 2))
    for i in range(2):
        f[:, i] = np.bincount(cells.ravel(), weights=(fa * b[i]).ravel(), minlength=n_nodes)
    return f


class DeadLoads:
    """External forces of all dead tractions, point loads and body forces of a problem.

    Parameters
    ----------
    mesh : Mesh
    geometry : GaussGeometry
        The problem's Gauss-point geometry (its N and dV integrate the body force).
    loads : sequence of Traction, PointLoad, BodyForce
    thickness : float
        m.
    """

    def __init__(self, mesh: Mesh, geometry: GaussGeometry, loads: Sequence, thickness: float = 1.0):
        _, line = element_by_name(mesh.cell_type)
        q = gauss_line(3)  # exact for a straight 3-node edge (N quadratic, |dX/dξ| constant)
        N, dN, w = line.shape(q.points), line.gradient(q.points), q.weights * thickness
        self.items: list[tuple[Program, np.ndarray]] = []
        for load in loads:
            if isinstance(load, Traction):
                edges = resolve_edges(mesh, load.edges)
                if callable(load.t):  # t(X) at the edges' points
                    Xq = np.einsum("qb,ebj->eqj", N, mesh.points[edges])
                    tq = np.asarray(load.t(Xq.reshape(-1, 2)), dtype=float).reshape(Xq.shape)
                else:
                    tq = np.asarray(load.t, dtype=float)
                f = traction_vector(mesh.points, edges, N, dN, w, tq)
            elif isinstance(load, PointLoad):
                nodes = resolve_nodes(mesh, load.nodes)
                if nodes.size == 0:
                    raise ValueError(f"point load on an empty node set {load.nodes!r}")
                f = point_vector(mesh.n_nodes, nodes, np.asarray(load.force, dtype=float) * thickness)
            elif isinstance(load, BodyForce):
                f = body_vector(geometry.N, geometry.dV, mesh.cells, mesh.n_nodes, np.asarray(load.b, dtype=float))
            else:
                raise TypeError(f"not a dead load: {type(load).__name__}")
            self.items.append((load.program, f.ravel()))
        self.n_dof = 2 * mesh.n_nodes

    def __bool__(self) -> bool:
        return bool(self.items)

    def force(self, t: float) -> np.ndarray:
        """f_ext (n_dof,) in N at pseudo-time t."""
        f = np.zeros(self.n_dof)
        for program, fk in self.items:
            f += program(t) * fk
        return f

    def breakpoints(self) -> np.ndarray:
        """The kinks of the loads' programs."""
        pts = [p.breakpoints for p, _ in self.items]
        return np.unique(np.concatenate(pts)) if pts else np.zeros(0)
