"""The discrete system of one problem: FE operators, Dirichlet partition, loads and timers."""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp  # type: ignore[import-untyped]  # scipy ships no type information
from scipy.sparse.csgraph import reverse_cuthill_mckee  # type: ignore[import-untyped]  # as scipy.sparse

from .assembly import Assembler
from .boundary import DirichletPartition, DisplacementBC, Pressure
from .dead_loads import DEAD_LOADS, DeadLoads
from .element_quad import element_by_name
from .group_constraint import gradient_operator
from .kinematics import GaussGeometry, deformation_gradient
from .linsolve import BandLU
from .loads import _R, PressureLoads
from .mesh import Mesh
from .quadrature import gauss_line

__all__ = ["DiscreteSystem", "Timer"]


class Timer:
    """Accumulates wall time (s) per category: ``with timer("assembly"): ...``."""

    def __init__(self):
        self.seconds = defaultdict(float)
        self._key = None

    def __call__(self, key: str):
        self._key = key
        return self

    def __enter__(self):
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds[self._key] += time.perf_counter() - self._t0
        return False

    def snapshot(self) -> dict:
        return dict(self.seconds)


def _check_pivots(diag_u: np.ndarray, ratio: float = 1e-13) -> None:
    """Raise RuntimeError for a (numerically) singular K_ff: min |U_ii| < ratio · max |U_ii|."""
    d = np.abs(diag_u)
    if d.size and (not np.all(np.isfinite(d)) or d.min() <= ratio * d.max()):
        raise RuntimeError(f"singular K_ff (pivot ratio {d.min() / max(d.max(), 1e-300):.1e})")


class DiscreteSystem:
    """FE operators of a problem, built once (geometry, CSR pattern, free/prescribed block maps).

    Parameters
    ----------
    mesh : Mesh
    bcs : list of DisplacementBC
    pressures : list of Pressure, Traction, PointLoad, BodyForce
        The external loads (pressures, and the dead loads of :mod:`~femdem_macro.fe.dead_loads`).
    quadrature_order : int, optional
        Quadrilaterals: Gauss points per direction (2 → 2×2, 3 → 3×3), default 2. Triangles: points of
        the triangle rule (1, 3 or 6), default 1 for T3 and 3 for T6.
    thickness : float
        Out-of-plane thickness, m (plane strain: forces in N per ``thickness``).
    """

    def __init__(
        self,
        mesh: Mesh,
        bcs: list[DisplacementBC],
        pressures: Sequence[Pressure] = (),
        quadrature_order: int | None = None,
        thickness: float = 1.0,
    ):
        self.mesh = mesh
        element, _ = element_by_name(mesh.cell_type)
        self.quadrature = element.quadrature(quadrature_order or element.default_order)
        self.geometry = GaussGeometry.build(mesh, self.quadrature, thickness)
        self.assembler = Assembler(mesh.cells, mesh.n_nodes, self.geometry)
        self.partition = DirichletPartition(mesh, bcs)
        self.loads = PressureLoads(mesh, [p for p in pressures if isinstance(p, Pressure)], thickness)
        self.dead_loads = DeadLoads(mesh, self.geometry, [p for p in pressures if isinstance(p, DEAD_LOADS)], thickness)
        unknown = [type(p).__name__ for p in pressures if not isinstance(p, (Pressure, *DEAD_LOADS))]
        if unknown:
            raise TypeError(f"not a load: {unknown}")
        self.thickness = thickness
        self.timer = Timer()
        self.dense_limit = 150  # free dofs up to which the LU keeps the natural order (no reordering)
        self._perm: np.ndarray | None = None  # reverse Cuthill-McKee order of K_ff (its pattern is fixed)
        self._B: np.ndarray | None = None  # the gradient operator (gradient_operator), built on first use
        self._block_maps()
        self._boundary_operator()

    # ---- blocks of the CSR pattern -------------------------------------------------------------
    def _block_maps(self):
        asm, n = self.assembler, self.assembler.n_dof
        rows = np.repeat(np.arange(n), np.diff(asm.indptr))
        cols = asm.indices
        loc = -np.ones(n, dtype=np.int64)
        f, p = self.partition.free, self.partition.prescribed
        loc[f] = np.arange(f.size)
        is_free = loc >= 0
        locp = -np.ones(n, dtype=np.int64)
        locp[p] = np.arange(p.size)
        # the selected entries keep the row-major order of the full CSR data, and the free/prescribed
        # renumbering is monotonic, so the blocks' CSR structure is fixed: cache indices and indptr
        nf = f.size
        self._ff = np.flatnonzero(is_free[rows] & is_free[cols])
        self._fp = np.flatnonzero(is_free[rows] & ~is_free[cols])
        self._ff_struct = (
            loc[cols[self._ff]].astype(np.int32),
            np.searchsorted(loc[rows[self._ff]], np.arange(nf + 1)).astype(np.int32),
        )
        self._fp_struct = (
            locp[cols[self._fp]].astype(np.int32),
            np.searchsorted(loc[rows[self._fp]], np.arange(nf + 1)).astype(np.int32),
        )

    def blocks(self, data: np.ndarray):
        """K_ff and K_fp (CSR, cached structure) from the full CSR data."""
        nf, npr = self.partition.free.size, self.partition.prescribed.size
        Kff = sp.csr_matrix((data[self._ff], *self._ff_struct), shape=(nf, nf))
        Kfp = sp.csr_matrix((data[self._fp], *self._fp_struct), shape=(nf, npr))
        return Kff, Kfp

    # ---- operators -----------------------------------------------------------------------------
    def F(self, u: np.ndarray) -> np.ndarray:
        """Deformation gradients at all Gauss points, flattened to (n_el·n_q, 2, 2)."""
        with self.timer("fe_kinematics"):
            return deformation_gradient(self.geometry, self.assembler.gather(u)).reshape(-1, 2, 2)

    def internal_force(self, P_flat: np.ndarray) -> np.ndarray:
        with self.timer("fe_assembly"):
            return self.assembler.internal_force(P_flat.reshape(self.geometry.dV.shape + (2, 2)))

    def external_force(self, u: np.ndarray, t: float) -> np.ndarray:
        with self.timer("fe_assembly"):
            f = self.loads.force(u, t)
            if self.dead_loads:
                f = f + self.dead_loads.force(t)
            return f

    def breakpoints(self) -> np.ndarray:
        """The kinks of the displacement programs and of the dead loads' programs (the steps end on them)."""
        bp = self.partition.breakpoints()
        if self.dead_loads:
            bp = np.unique(np.concatenate([bp, self.dead_loads.breakpoints()]))
        return bp

    def stiffness_data(self, A_flat: np.ndarray, t: float) -> np.ndarray:
        """CSR data of K = K_material+geometric (+ follower load stiffness) at t."""
        with self.timer("fe_assembly"):
            asm = self.assembler
            data = asm.csr_data(asm.element_stiffness(A_flat.reshape(self.geometry.dV.shape + (2, 2, 2, 2))))
            extra = self.loads.stiffness_entries(t)
            if extra is not None:
                r, c, v = extra
                data += np.bincount(asm.positions(r, c), weights=v, minlength=data.size)
            return data

    def factorize(self, data: np.ndarray, extra_ff: np.ndarray | None = None) -> tuple[BandLU, sp.csr_matrix]:
        """LU of K_ff (+ ``extra_ff``, a dense (n_free, n_free) term such as the shared-history
        penalty of :mod:`~femdem_macro.fe.group_constraint`) and the K_fp block; returns (factor, Kfp).

        :class:`~femdem_macro.fe.linsolve.BandLU` (band LU with partial pivoting in a numba kernel,
        the same bits on every CPU; LAPACK's and SuperLU's results depend on the OpenBLAS kernel the
        CPU selects): in the natural dof order up to ``dense_limit`` free dofs, reordered by reverse
        Cuthill-McKee beyond (the order is computed once: the pattern of K_ff is fixed).
        """
        with self.timer("fe_solve"):
            Kff, Kfp = self.blocks(data)
            n = Kff.shape[0]
            if extra_ff is not None:
                Kff = sp.csr_matrix(Kff.toarray() + extra_ff)
                perm = np.arange(n, dtype=np.int64) if n <= self.dense_limit else None  # its own pattern
            elif n <= self.dense_limit:
                perm = np.arange(n, dtype=np.int64)
            else:
                if self._perm is None or self._perm.size != n:
                    pattern = sp.csr_matrix((np.ones(Kff.nnz), Kff.indices, Kff.indptr), shape=Kff.shape)
                    pattern = (pattern + pattern.T).tocsr()
                    self._perm = np.asarray(reverse_cuthill_mckee(pattern, symmetric_mode=True), dtype=np.int64)
                perm = self._perm
            if not np.all(np.isfinite(Kff.data)):
                raise RuntimeError("singular K_ff (non-finite entries)")
            lu = BandLU(Kff, perm=perm)
            _check_pivots(lu.diag_u)
            return lu, Kfp

    def gradient_operator(self) -> np.ndarray:
        """B (n_gp·4, n_dof) with F(u) − I = B u (1/m), built on first use and kept."""
        if self._B is None:
            self._B = gradient_operator(self)
        return self._B

    def solve(self, lu: BandLU, rhs: np.ndarray) -> np.ndarray:
        """du_f = K_ff⁻¹ rhs."""
        with self.timer("fe_solve"):
            return lu.solve(rhs)

    # ---- boundary average of the displacement gradient -----------------------------------------
    def _boundary_operator(self):
        _, line = element_by_name(self.mesh.cell_type)
        q = gauss_line(3)
        edges = self.mesh.boundary_edges()
        X = self.mesh.points[edges]
        tang = np.einsum("qb,ebj->eqj", line.gradient(q.points), X)
        nds = np.einsum("ij,eqj->eqi", _R, tang) * q.weights[None, :, None]  # N_J dS per point
        self._bnd = (edges, line.shape(q.points), nds)
        self.volume = float(self.geometry.dV.sum()) / self.thickness

    def boundary_average_F(self, u: np.ndarray) -> np.ndarray:
        r"""F̄ = I + (1/V₀) ∮ u ⊗ N dS from the boundary displacements, shape (2, 2)."""
        edges, N, nds = self._bnd
        ue = u.reshape(-1, 2)[edges]  # (e, b, i)
        uq = np.einsum("qb,ebi->eqi", N, ue)
        return np.eye(2) + np.einsum("eqi,eqJ->iJ", uq, nds) / self.volume
