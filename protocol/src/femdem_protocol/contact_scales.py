"""Contact stiffness scales of the DEM law, in plain float arithmetic (no numba needed).

One definition of each scale for all three packages: the macro side (studies, time-step checks)
calls these Python functions; the DEM kernels call njit twins compiled from these very functions
(:mod:`femdem_rve.contact_parts`), so the operation order, and hence every bit, is the same.

Per metre thickness (2D discs):

* disc-disc normal stiffness ``k_n = 2 E R_1 R_2 / (R_1 + R_2)`` [N/m/m] (:func:`normal_stiffness`),
* disc-wall normal stiffness ``k_n = 2 E R`` (the limit ``R_2 -> inf``, :func:`wall_normal_stiffness`),
* tangential stiffness ``k_s = (k_s / k_n) k_n`` (:func:`tangential_stiffness`).

The periodic cell's force kernel and its contact-network tangent multiply by the reciprocal of the
radius sum (``... * (1 / (R_1 + R_2))``) where the specimens and the time-step rule divide; the two
forms differ in the last bit for some radii, so both are kept, each under one name
(:func:`normal_stiffness` and :func:`normal_stiffness_recip`), until a change that is allowed to move
the golden hashes merges them.
"""

from __future__ import annotations

__all__ = ["normal_stiffness", "normal_stiffness_recip", "wall_normal_stiffness", "tangential_stiffness"]


def normal_stiffness(e_mod, r1, r2):
    """Disc-disc normal stiffness ``k_n = 2 E R_1 R_2 / (R_1 + R_2)`` [N/m/m].

    Parameters
    ----------
    e_mod : contact modulus ``E`` [Pa]; r1, r2 : radii [m] (floats or arrays of one shape).
    """
    return e_mod * 2.0 * r1 * r2 / (r1 + r2)


def normal_stiffness_recip(e_mod, r1, r2):
    """:func:`normal_stiffness` in the periodic cell's operation order, ``2 E R_1 R_2 (1 / (R_1 + R_2))``
    [N/m/m] (the same value up to the last bit; see the module docstring)."""
    return e_mod * 2.0 * r1 * r2 * (1.0 / (r1 + r2))


def wall_normal_stiffness(e_mod, r):
    """Disc-wall normal stiffness ``k_n = 2 E R`` [N/m/m], the limit of :func:`normal_stiffness` for a
    wall of infinite radius (``e_mod`` [Pa], ``r`` [m])."""
    return e_mod * 2.0 * r


def tangential_stiffness(kn, ks_kn):
    """Tangential stiffness ``k_s = (k_s/k_n) k_n`` [N/m/m] of a contact of normal stiffness ``kn``."""
    return ks_kn * kn
