"""The parts a contact law is composed of: small pure ``@njit`` functions of one pair's scalars.

Each part is one physical element (per metre thickness, compression positive):

* :func:`normal_stiffness`, :func:`tangential_stiffness`: ``k_n = 2 E R_i R_j / (R_i + R_j)``,
  ``k_s = (k_s/k_n) k_n`` (njit twins of :mod:`femdem_protocol.contact_scales`, the one definition);
* :func:`contact_frame`: distance, normal, tangent and lever arms of a pair;
* :func:`pair_strain`: overlap and relative normal / tangential displacement over the step;
* :func:`normal_spring`: ``F_n = k_n delta``;
* :func:`tangential_spring`: ``F_s <- F_s - k_s du_t`` (incremental);
* :func:`dashpot`: ``c_n v_n = 2 zeta sqrt(m_eff k_n) v_n`` (subtracted from ``F_n``);
* :func:`coulomb_limit`, :func:`coulomb_slider`: ``|F_s| <= max(0, F_s,coh + F_n tan mu)``;
* :func:`bond_fails_in_tension`: ``F_n < -F_n,min`` breaks a brittle bond;
* :func:`bond_integrity`, :func:`softening_bond`: a bond with linear softening;
* :func:`rolling_moment`: ``M <- M - k_r (omega_j - omega_i) dt``, ``|M| <= eta R_eff F_n``;
  :func:`rolling_moment_yade`: YADE's ``k_r = alpha_r k_s R_i R_j``, ``|M| <= eta min(R_i, R_j) |F_n|``;
* :func:`bond_strength_yade`: YADE's ``a = C min(R_i, R_j)^2``.

:func:`femdem_rve.contact_law.pair_force` composes them into the pair law that the periodic cell
(:func:`femdem_rve.contact_law.contact_forces`) and the bounded specimens
(:mod:`femdem_rve.specimen.kernel`) both call; the specimens' disc-wall contact uses the same parts.
Every part keeps the operation order of the expression it came from (bitwise results).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from femdem_protocol import contact_scales

from .kernel_bundles import ContactFrame, PairForce, PairStrain

__all__ = [
    "normal_stiffness",
    "normal_stiffness_recip",
    "wall_normal_stiffness",
    "tangential_stiffness",
    "reduced_mass",
    "contact_frame",
    "pair_strain",
    "normal_spring",
    "tangential_spring",
    "dashpot",
    "coulomb_limit",
    "coulomb_slider",
    "bond_fails_in_tension",
    "bond_integrity",
    "softening_bond",
    "rolling_moment",
    "rolling_moment_yade",
    "bond_strength_yade",
    "inactive",
]

_JIT: dict[str, Any] = dict(cache=True, nogil=True, error_model="numpy")
#: the scalar parts are inlined in numba IR (no call, no status check in the pair law's hot path)
_JIT_INLINE: dict[str, Any] = dict(_JIT, inline="always")

#: njit twins of the plain-float definitions in :mod:`femdem_protocol.contact_scales` (protocol does not
#: depend on numba; compiling the very same functions keeps one definition and its operation order)
normal_stiffness = njit(**_JIT_INLINE)(contact_scales.normal_stiffness)
normal_stiffness_recip = njit(**_JIT_INLINE)(contact_scales.normal_stiffness_recip)
wall_normal_stiffness = njit(**_JIT_INLINE)(contact_scales.wall_normal_stiffness)
tangential_stiffness = njit(**_JIT_INLINE)(contact_scales.tangential_stiffness)


@njit(**_JIT_INLINE)
def reduced_mass(mass_i, mass_j):
    """``m_eff = m_i m_j / (m_i + m_j)`` [kg/m]."""
    return mass_i * mass_j / (mass_i + mass_j)


@njit(**_JIT_INLINE)
def contact_frame(lx, ly, ri, rj):
    """:data:`~femdem_rve.kernel_bundles.ContactFrame` of a pair with branch ``(lx, ly)`` from i to j
    [m] (``d = |l| > 0``) and radii ``ri, rj`` [m]: ``n = l / d``, ``t = (-n_y, n_x)``, lever arms
    ``a_i = d R_i / (R_i + R_j)``, ``a_j = d R_j / (R_i + R_j)``."""
    d = np.sqrt(lx * lx + ly * ly)
    inv_d = 1.0 / d
    inv_rs = 1.0 / (ri + rj)
    nx = lx * inv_d
    ny = ly * inv_d
    return ContactFrame(d, nx, ny, -ny, nx, d * ri * inv_rs, d * rj * inv_rs)


@njit(**_JIT_INLINE)
def pair_strain(frame, kin, d_eq, dt):
    """:data:`~femdem_rve.kernel_bundles.PairStrain` over the step: ``delta = d_eq - d`` [m],
    ``du_n = n . du``, ``du_t = t . du - W dt d - (omega_i a_i + omega_j a_j) dt`` [m]
    (``kin`` a :data:`~femdem_rve.kernel_bundles.PairKinematics`, ``dt`` [s])."""
    dun = kin.dux * frame.nx + kin.duy * frame.ny
    dut = (
        kin.dux * frame.tx
        + kin.duy * frame.ty
        - kin.wdt * frame.d
        - (kin.omega_i * frame.ai + kin.omega_j * frame.aj) * dt
    )
    return PairStrain(d_eq - frame.d, dun, dut)


@njit(**_JIT_INLINE)
def normal_spring(kn, delta):
    """Elastic normal force ``F_n = k_n delta`` [N/m] (compression positive)."""
    return kn * delta


@njit(**_JIT_INLINE)
def tangential_spring(fs_old, ks, dut):
    """Trial tangential force ``F_s - k_s du_t`` [N/m] (incremental, before the slider)."""
    return fs_old - ks * dut


@njit(**_JIT_INLINE)
def dashpot(zeta, meff, kn, vn):
    """Normal dashpot force ``c_n v_n = 2 zeta sqrt(m_eff k_n) v_n`` [N/m] (subtract it from ``F_n``;
    ``v_n`` [m/s] the normal approach velocity, negative on approach)."""
    return 2.0 * zeta * np.sqrt(meff * kn) * vn


@njit(**_JIT_INLINE)
def coulomb_limit(fn_el, tan_mu, is_bonded, fs_max):
    """Largest tangential force ``max(0, F_n tan mu [+ F_s,max of an intact bond])`` [N/m]."""
    fsmax = fn_el * tan_mu
    if is_bonded:
        fsmax += fs_max
    if fsmax < 0.0:
        fsmax = 0.0
    return fsmax


@njit(**_JIT_INLINE)
def coulomb_slider(fs_trial, fs_limit):
    """The trial tangential force clipped to ``|F_s| <= fs_limit`` [N/m] (sliding keeps the sign)."""
    if abs(fs_trial) > fs_limit:
        return fs_limit if fs_trial > 0.0 else -fs_limit
    return fs_trial


@njit(**_JIT_INLINE)
def bond_fails_in_tension(fn_el, fn_min):
    """True when a brittle bond's elastic normal force is below its tensile strength, ``F_n < -F_n,min``."""
    return fn_el < -fn_min


@njit(**_JIT_INLINE)
def inactive(broken, fn_el, ai, aj, kappa):
    """:data:`~femdem_rve.kernel_bundles.PairForce` of a pair that exerts no force this step."""
    return PairForce(False, broken, 0.0, 0.0, 0.0, 0.0, fn_el, ai, aj, kappa)


@njit(**_JIT_INLINE)
def bond_integrity(kappa, soft):
    """Integrity ``1 - D`` [-] of a softening bond with damage history ``kappa`` and softening
    ratio ``soft = r``: 1 for ``kappa <= 1`` (elastic), ``(1 - (kappa - 1) / r) / kappa`` on the
    softening branch (secant to the linear envelope), 0 from ``kappa >= 1 + r`` (removed)."""
    if kappa <= 1.0:
        return 1.0
    w = (1.0 - (kappa - 1.0) / soft) / kappa
    return w if w > 0.0 else 0.0


@njit(**_JIT)
def softening_bond(frame, strain, bodies, law, bond, fs_old, dt, zeta, soft):
    """An intact bond with linear softening (a cohesive law with a finite softening length);
    the part of :func:`femdem_rve.contact_law.pair_force` that replaces the brittle bond when
    ``soft`` is given.

    Undamaged (effective) forces: ``F_n0 = kn delta`` (``delta = d_eq - d``, compression
    positive), ``F_s0 <- F_s0 - ks dut`` (incremental, as the brittle bond).  Their use of the
    bond's strength is ``f = max(-F_n0 / F_n,min, |F_s0| / (F_s,max + max(F_n0, -F_n,min) tan mu))``
    (the brittle bond's two failure criteria, so the elastic limit ``f = 1`` is the brittle
    bond's strength); the damage history ``kappa`` is the largest ``f`` above 1 reached so far
    (irreversible; 0 while the bond has never reached its strength).
    Integrity ``w = 1 - D`` (:func:`bond_integrity`) follows from the linear envelope: on
    monotonic loading the force falls linearly from the strength at ``f = 1`` to zero at
    ``f = 1 + r``; in pure tension ``F = F_n,min (1 - (u - u0) / w_c)`` with the opening
    ``u = -delta``, ``u0 = F_n,min / kn`` and the softening length ``w_c = r u0`` [m], so the
    work to full separation is ``F_n,min u0 (1 + r) / 2`` [J/m] (per metre thickness); in
    shear likewise with ``u0 = (F_s,max + F_n0 tan mu) / ks``.  Forces carried:
    ``F_n = F_n0`` in compression (a closed crack transmits compression undamaged),
    ``w F_n0`` in tension, ``F_s = w F_s0`` (unloading and reloading are elastic along the
    secant ``w k``, at reduced stiffness and strength); the normal dashpot acts undamaged.
    The bond is removed when ``kappa >= 1 + r``: ``broken`` is 1 when the tensile term of
    ``f`` dominates, else 2; the pair then acts as an unbonded frictional contact (inactive
    when ``delta <= 0``), as after a brittle failure.  ``fs_old`` is the carried (damaged)
    force ``w(kappa) F_s0``.

    Parameters
    ----------
    frame : :data:`~femdem_rve.kernel_bundles.ContactFrame`; strain : its
        :data:`~femdem_rve.kernel_bundles.PairStrain`; bodies : :data:`~femdem_rve.kernel_bundles.PairBodies`;
    law : :data:`~femdem_rve.kernel_bundles.PairLaw`; bond : :data:`~femdem_rve.kernel_bundles.Bond`;
    fs_old [N/m]; dt [s]; zeta : dashpot ratio or None; soft : softening ratio ``r`` [-].

    Returns
    -------
    :data:`~femdem_rve.kernel_bundles.PairForce`
    """
    kn = law.kn
    tan_mu = law.tan_mu
    fn_min = bond.fn_min
    kappa = bond.kappa
    delta = strain.delta
    fs0 = fs_old
    if kappa > 1.0:
        w_old = bond_integrity(kappa, soft)
        fs0 = fs_old / w_old if w_old > 0.0 else 0.0
    fs0 = tangential_spring(fs0, tangential_stiffness(kn, law.ks_kn), strain.dut)
    fn0 = normal_spring(kn, delta)
    # utilisations, evaluated only where they exceed the history (no division on the elastic path)
    kref = max(kappa, 1.0)
    ut = 0.0
    if fn0 < -kref * fn_min:
        ut = -fn0 / fn_min if fn_min > 0.0 else np.inf
    us = 0.0
    den = bond.fs_max + max(fn0, -fn_min) * tan_mu
    if abs(fs0) > kref * den:
        us = abs(fs0) / den if den > 0.0 else np.inf
    k_new = max(kappa, ut, us)
    if k_new >= 1.0 + soft:
        brk = 1 if ut >= us else 2
        if delta <= 0.0:
            return inactive(brk, fn0, frame.ai, frame.aj, k_new)
        fsc = coulomb_slider(fs0, max(fn0 * tan_mu, 0.0))
        fnt = fn0
        brk_state = brk
    elif k_new > 1.0:
        w = bond_integrity(k_new, soft)
        fnt = fn0 if fn0 >= 0.0 else w * fn0
        fsc = w * fs0
        brk_state = 0
    else:
        fnt = fn0
        fsc = fs0
        brk_state = 0
    if zeta is not None:
        fnt = fnt - dashpot(zeta, reduced_mass(bodies.mass_i, bodies.mass_j), kn, strain.dun / dt)
    fx = fnt * frame.nx + fsc * frame.tx
    fy = fnt * frame.ny + fsc * frame.ty
    return PairForce(True, brk_state, fx, fy, fsc, fnt, fn0, frame.ai, frame.aj, k_new)


@njit(**_JIT_INLINE)
def rolling_moment(m_old, bodies, kin, law, roll, dt, fn_el):
    """Rolling resistance (contact moment) of one pair, shared by the periodic cell and the bounded
    specimens: the new moment ``M`` [N m/m] exerted by i on j (``+M`` on j, ``-M`` on i).

    ``M <- m_old - kr (omega_j - omega_i) dt``, then ``|M| <= eta R_eff max(fn_el, 0)``, with
    ``R_eff = ri rj / (ri + rj)`` [m] and ``kr = roll.kr`` [N m/rad/m] when > 0, else
    ``kr = roll.beta ks_kn kn R_eff^2``; ``bodies`` (radii), ``kin`` (spins [rad/s]), ``law``
    (``kn`` [N/m/m], ``ks_kn``) and ``roll`` the :mod:`femdem_rve.kernel_bundles` tuples, ``dt`` [s],
    ``fn_el = kn delta`` [N/m] (compression positive: a pair in tension carries no moment).
    """
    ri = bodies.ri
    rj = bodies.rj
    reff = ri * rj * (1.0 / (ri + rj))
    if roll.kr > 0.0:
        kr = roll.kr
    else:
        kr = roll.beta * tangential_stiffness(law.kn, law.ks_kn) * reff * reff
    mc = m_old - kr * (kin.omega_j - kin.omega_i) * dt
    return coulomb_slider(mc, roll.eta * reff * max(fn_el, 0.0))


@njit(**_JIT_INLINE)
def bond_strength_yade(strength_pa, ri, rj):
    """YADE's bond strength ``a = C min(R_i, R_j)^2`` (``Ip2_CohFrictMat_CohFrictMat_CohFrictPhys``:
    "the adhesion will be a_i = C_i min(R_1, R_2)^2", https://yade-dem.org/doc/yade.wrapper.html
    #yade.wrapper.Ip2_CohFrictMat_CohFrictMat_CohFrictPhys) of a stress ``strength_pa`` [Pa] and radii
    [m]: YADE's force [N] taken as femdem's force per metre of thickness [N/m] (module
    :mod:`femdem_rve.params`)."""
    rmin = min(ri, rj)
    return strength_pa * (rmin * rmin)


@njit(**_JIT_INLINE)
def rolling_moment_yade(m_old, bodies, kin, law, roll, dt, fn_el):
    """Rolling moment of an intact bond as YADE's ``Law2_ScGeom6D_CohFrictPhys_CohesionMoment``
    (incremental form, ``useIncrementalForm = True``; in 2D the total form gives the same elastic
    moment): ``M <- m_old - k_r (omega_j - omega_i) dt`` [N m/m], then ``|M| <= eta min(R_i, R_j) |F_n|``.

    ``k_r = roll.kr`` [N m/rad/m] when > 0, else ``k_r = alpha_r k_s R_i R_j`` with ``alpha_r =
    roll.beta`` (YADE's ``alphaKr``: "the rotational stiffnesses are defined by k_s alpha_i R_1 R_2",
    https://yade-dem.org/doc/yade.wrapper.html#yade.wrapper.Ip2_CohFrictMat_CohFrictMat_CohFrictPhys);
    ``eta = roll.eta`` (``etaRoll``; YADE's ``maxRollPl = min(etaRoll_1 R_1, etaRoll_2 R_2)`` and
    ``|M| <= maxRollPl |F_n|``, ``pkg/dem/CohesiveFrictionalContactLaw.cpp``); ``fn_el = kn delta``
    [N/m], its magnitude (tension included, as YADE's ``normalForce.norm()``). Arguments as
    :func:`rolling_moment`; the caller applies it on intact bonds only."""
    ri = bodies.ri
    rj = bodies.rj
    if roll.kr > 0.0:
        kr = roll.kr
    else:
        kr = roll.beta * tangential_stiffness(law.kn, law.ks_kn) * (ri * rj)
    mc = m_old - kr * (kin.omega_j - kin.omega_i) * dt
    return coulomb_slider(mc, roll.eta * min(ri, rj) * abs(fn_el))
