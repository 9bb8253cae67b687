"""Contact law kernel: linear spring, Mohr-Coulomb slider, optional bond, rolling and dashpot.

Contact ``c`` joins discs ``i = pi[c]`` and ``j = pj[c]`` (i < j) through the periodic
image ``img[c]`` of ``j``: branch vector ``l = h (s_j + img - s_i)`` [m], distance
``d = |l|``, normal ``n = l / d`` (from i to j), tangent ``t = (-n_y, n_x)``,
overlap ``delta = R_i + R_j - d`` [m].

Force exerted by ``i`` on ``j`` (per metre thickness) is ``f = F_n n + F_s t`` with
``F_n`` compression positive:

* ``F_n = kn delta`` (+ ``- c_n v_n`` when viscous, ``v_n = n . v_rel``),
* ``F_s <- F_s - ks (t . du_rel)``, incremental, stored as a scalar in the rotating
  contact frame; lever arms ``a_i = d R_i / (R_i + R_j)``, ``a_j = d R_j / (R_i + R_j)``
  (``a_i + a_j = d``: exact angular momentum balance and objectivity),
* Mohr-Coulomb ``|F_s| <= max(0, [F_s,max] + kn delta tan mu)``; bonded contacts add
  ``F_s,max`` and resist tension down to ``kn delta >= -F_n,min``; exceeding either
  breaks the bond for good; an unbonded contact carries no tension and is dropped
  (history reset) when ``delta <= 0``,
* rolling: ``M <- M - kr (omega_j - omega_i) dt``, ``|M| <= eta R_eff kn delta``.

Disc ``j`` receives ``+f`` and torque ``-a_j F_s + M``, disc ``i`` ``-f`` and
``-a_i F_s - M``.  Spin ``omega`` is relative to the rotation of the cell; the
integrator passes a rotation-free ``L dt`` and ``W dt = 0`` (kept as an argument for
schemes that carry the spin in ``L``).

The law of one pair is :func:`pair_force` (pure, also called by the bounded specimens'
kernel), its rolling resistance :func:`rolling_moment` (likewise shared); :func:`contact_forces`
is the cell loop around them (periodic branch vector, history arrays, stress sums).  A bond with linear softening
(:func:`softening_bond`) is an option of the specimens only: the periodic cell passes
``soft = None``.

Effects off are passed as ``None`` (``bonded``, ``mr``, ``zeta``): numba compiles a
separate specialisation where the ``is None`` branches are pruned, so an effect that
is off costs nothing in the hot loop.

Numba caches each kernel by its own file: after a change here, the cached callers
(``integrate.py``, ``specimen/kernel.py``) keep the old law compiled in until their files
change too or their ``__pycache__`` is removed (a fresh checkout compiles everything).
"""
from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["contact_forces", "pair_force", "rolling_moment", "softening_bond", "bond_integrity"]


@njit(cache=True, nogil=True, error_model="numpy")
def bond_integrity(kappa, soft):
    """Integrity ``1 - D`` [-] of a softening bond with damage history ``kappa`` and softening
    ratio ``soft = r``: 1 for ``kappa <= 1`` (elastic), ``(1 - (kappa - 1) / r) / kappa`` on the
    softening branch (secant to the linear envelope), 0 from ``kappa >= 1 + r`` (removed)."""
    if kappa <= 1.0:
        return 1.0
    w = (1.0 - (kappa - 1.0) / soft) / kappa
    return w if w > 0.0 else 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def softening_bond(nx, ny, tx, ty, ai, aj, dun, dut, delta, kn, ks, tan_mu, dt, fs_old, fn_min,
                   fs_max, zeta, mass_i, mass_j, soft, kappa):
    """An intact bond with linear softening (a cohesive law with a finite softening length);
    the part of :func:`pair_force` that replaces the brittle bond when ``soft`` is given.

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
    force ``w(kappa) F_s0``.  The pair's kinematics (normal ``n``, tangent ``t``, lever arms
    ``ai, aj``, relative normal and tangential displacements ``dun, dut``) and ``ks`` come from
    :func:`pair_force`.  Returns :func:`pair_force`'s tuple.
    """
    fs0 = fs_old
    if kappa > 1.0:
        w_old = bond_integrity(kappa, soft)
        fs0 = fs_old / w_old if w_old > 0.0 else 0.0
    fs0 -= ks * dut
    fn0 = kn * delta
    # utilisations, evaluated only where they exceed the history (no division on the elastic path)
    kref = max(kappa, 1.0)
    ut = 0.0
    if fn0 < -kref * fn_min:
        ut = -fn0 / fn_min if fn_min > 0.0 else np.inf
    us = 0.0
    den = fs_max + max(fn0, -fn_min) * tan_mu
    if abs(fs0) > kref * den:
        us = abs(fs0) / den if den > 0.0 else np.inf
    k_new = max(kappa, ut, us)
    if k_new >= 1.0 + soft:
        brk = 1 if ut >= us else 2
        if delta <= 0.0:
            return False, brk, 0.0, 0.0, 0.0, 0.0, fn0, ai, aj, k_new
        fsmax = max(fn0 * tan_mu, 0.0)
        fsc = fs0
        if abs(fsc) > fsmax:
            fsc = fsmax if fsc > 0.0 else -fsmax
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
        meff = mass_i * mass_j / (mass_i + mass_j)
        fnt = fnt - 2.0 * zeta * np.sqrt(meff * kn) * (dun / dt)
    fx = fnt * nx + fsc * tx
    fy = fnt * ny + fsc * ty
    return True, brk_state, fx, fy, fsc, fnt, fn0, ai, aj, k_new


@njit(cache=True, nogil=True, error_model="numpy")
def pair_force(lx, ly, ri, rj, d_eq, kn, ks_kn, tan_mu, dux, duy, wdt, dt, omega_i, omega_j,
               fs_old, is_bonded, fn_min, fs_max, zeta, mass_i, mass_j, soft, kappa):
    """The contact law for one disc pair (no array access: shared by the periodic cell and
    the bounded specimens, :mod:`femdem_rve.specimen.kernel`).

    Parameters
    ----------
    lx, ly : branch vector from i to j [m] (``d = |l| > 0``); ri, rj : radii [m].
    d_eq : distance of zero normal force [m]: ``ri + rj`` (geometric overlap), or a
        bond's equilibrium length (specimens); ``delta = d_eq - d``.
    kn [N/m/m], ks_kn, tan_mu [-]; dux, duy : displacement of j relative to i over the
        step [m], rotations excluded; wdt : ``W dt`` [rad]; dt [s]; omega_i, omega_j
        [rad/s]; fs_old : tangential force of the previous step [N/m].
    is_bonded : intact bond; fn_min, fs_max : its tensile and cohesive strength [N/m]
        (used only when bonded).
    zeta : dashpot ratio or None (branch pruned); mass_i, mass_j [kg/m].
    soft : softening ratio ``r = w_c / u_0`` [-] of a bonded pair, or None (the brittle
        bond; branch pruned); kappa : the bond's damage history (see
        :func:`softening_bond`; 0 for a fresh bond, passed through unchanged when ``soft``
        is None or the pair is not bonded).

    Returns
    -------
    ``(active, broken, fx, fy, fs, fn, fn_el, ai, aj, kappa)``: ``active`` False when the pair
    exerts no force this step (a bond that broke with ``delta <= 0``: reset the history);
    ``broken`` 0, 1 (tension) or 2 (shear) when the bond broke this step; ``(fx, fy)``
    force on j [N/m] (``-f`` on i); ``fs`` the new tangential force, ``fn`` the total
    normal force (dashpot included), ``fn_el = kn delta``; ``ai, aj`` the lever arms [m]
    (torques ``-ai fs`` on i and ``-aj fs`` on j); ``kappa`` the new damage history.
    """
    d = np.sqrt(lx * lx + ly * ly)
    inv_d = 1.0 / d
    inv_rs = 1.0 / (ri + rj)
    nx = lx * inv_d
    ny = ly * inv_d
    tx = -ny
    ty = nx
    delta = d_eq - d
    fn_el = kn * delta
    bond = is_bonded
    brk = 0
    ai = d * ri * inv_rs
    aj = d * rj * inv_rs
    dun = dux * nx + duy * ny
    dut = dux * tx + duy * ty - wdt * d - (omega_i * ai + omega_j * aj) * dt
    ks = ks_kn * kn
    if soft is not None:
        if bond:
            return softening_bond(nx, ny, tx, ty, ai, aj, dun, dut, delta, kn, ks, tan_mu, dt, fs_old,
                                  fn_min, fs_max, zeta, mass_i, mass_j, soft, kappa)
    if bond:
        if fn_el < -fn_min:
            bond = False
            brk = 1
            if delta <= 0.0:
                return False, brk, 0.0, 0.0, 0.0, 0.0, fn_el, 0.0, 0.0, kappa
    fsc = fs_old - ks * dut
    fnt = fn_el
    if zeta is not None:
        meff = mass_i * mass_j / (mass_i + mass_j)
        fnt = fn_el - 2.0 * zeta * np.sqrt(meff * kn) * (dun / dt)
    fsmax = fn_el * tan_mu
    if bond:
        fsmax += fs_max
    if fsmax < 0.0:
        fsmax = 0.0
    if abs(fsc) > fsmax:
        if bond:
            bond = False
            brk = 2
            fsmax = max(fn_el * tan_mu, 0.0)
            if delta <= 0.0:
                return False, brk, 0.0, 0.0, 0.0, 0.0, fn_el, ai, aj, kappa
        fsc = fsmax if fsc > 0.0 else -fsmax
    fx = fnt * nx + fsc * tx
    fy = fnt * ny + fsc * ty
    return True, brk, fx, fy, fsc, fnt, fn_el, ai, aj, kappa


@njit(cache=True, nogil=True, error_model="numpy")
def rolling_moment(m_old, ri, rj, kn, ks_kn, kr_beta, kr_const, eta, omega_i, omega_j, dt, fn_el):
    """Rolling resistance (contact moment) of one pair, shared by the periodic cell and the bounded
    specimens: the new moment ``M`` [N m/m] exerted by i on j (``+M`` on j, ``-M`` on i).

    ``M <- m_old - kr (omega_j - omega_i) dt``, then ``|M| <= eta R_eff max(fn_el, 0)``, with
    ``R_eff = ri rj / (ri + rj)`` [m] and ``kr = kr_const`` [N m/rad/m] when > 0, else
    ``kr = kr_beta ks_kn kn R_eff^2``; ``kn`` [N/m/m], ``fn_el = kn delta`` [N/m] (compression
    positive: a pair in tension carries no moment), ``omega`` [rad/s], ``dt`` [s].
    """
    reff = ri * rj * (1.0 / (ri + rj))
    if kr_const > 0.0:
        kr = kr_const
    else:
        kr = kr_beta * (ks_kn * kn) * reff * reff
    mc = m_old - kr * (omega_j - omega_i) * dt
    mmax = eta * reff * max(fn_el, 0.0)
    if abs(mc) > mmax:
        mc = mmax if mc > 0.0 else -mmax
    return mc


@njit(cache=True, nogil=True, error_model="numpy")
def contact_forces(s, u, omega, radius, mass, h, ldt, wdt, dt,
                   pi, pj, img, m, fs, fn,
                   kn_const, e_mod, ks_kn, tan_mu,
                   bonded, coh_pa, ten_pa,
                   mr, kr_beta, kr_const, eta,
                   zeta,
                   f, torque, out, want_fsum):
    """Compute all contact forces; update contact history in place.

    Parameters
    ----------
    s, u : (n, 2) reduced positions [-] and fluctuating velocities [m/s].
    omega : (n,) spin relative to the cell spin [rad/s]; radius, mass (n,) [m], [kg/m].
    h : (2, 2) cell [m]; ldt : (2, 2) ``L dt`` of this step; wdt : ``W dt`` [rad].
    pi, pj : (cap,) int32; img : (cap, 2) int32; m : number of contacts in use.
    fs, fn : (cap,) tangential / total normal force [N/m], updated.
    kn_const : > 0 selects a constant kn [N/m/m], else ``kn = E 2 Ri Rj/(Ri+Rj)``.
    bonded : (cap,) uint8 or None; mr : (cap,) rolling moment [N m/m] or None;
    zeta : damping ratio or None.
    f, torque : (n, 2), (n,) output body force [N/m] and torque [N m/m] (accumulated).
    out : (8,) output ``[s_xx, s_xy, s_yx, s_yy]`` sums of ``f (x) l`` [N m/m],
        ``sum |f_c|`` (only when ``want_fsum``), active contacts, broken bonds, (unused).
    """
    h00 = h[0, 0]; h01 = h[0, 1]; h10 = h[1, 0]; h11 = h[1, 1]
    l00 = ldt[0, 0]; l01 = ldt[0, 1]; l10 = ldt[1, 0]; l11 = ldt[1, 1]
    sxx = 0.0; sxy = 0.0; syx = 0.0; syy = 0.0
    fsum = 0.0
    nact = 0
    broken = 0
    for c in range(m):
        i = pi[c]
        j = pj[c]
        dsx = s[j, 0] - s[i, 0] + img[c, 0]
        dsy = s[j, 1] - s[i, 1] + img[c, 1]
        lx = h00 * dsx + h01 * dsy
        ly = h10 * dsx + h11 * dsy
        ri = radius[i]
        rj = radius[j]
        rsum = ri + rj
        d2 = lx * lx + ly * ly
        is_bonded = False
        if bonded is not None:
            is_bonded = bonded[c] != 0
        if d2 >= rsum * rsum and not is_bonded:
            fs[c] = 0.0
            fn[c] = 0.0
            if mr is not None:
                mr[c] = 0.0
            continue
        if kn_const > 0.0:
            kn = kn_const
        else:
            kn = e_mod * 2.0 * ri * rj * (1.0 / rsum)
        fn_min = 0.0
        fs_max = 0.0
        if is_bonded:
            fn_min = ten_pa * 2.0 * min(ri, rj)
            fs_max = coh_pa * 2.0 * min(ri, rj)
        dux = (u[j, 0] - u[i, 0]) * dt + l00 * lx + l01 * ly
        duy = (u[j, 1] - u[i, 1]) * dt + l10 * lx + l11 * ly
        act, brk, fx, fy, fsc, fnt, fn_el, ai, aj, _ = pair_force(
            lx, ly, ri, rj, rsum, kn, ks_kn, tan_mu, dux, duy, wdt, dt, omega[i], omega[j],
            fs[c], is_bonded, fn_min, fs_max, zeta, mass[i], mass[j], None, 0.0)
        if bonded is not None:
            if brk != 0:
                bonded[c] = 0
                broken += 1
        if not act:
            fs[c] = 0.0
            fn[c] = 0.0
            if mr is not None:
                mr[c] = 0.0
            continue
        fs[c] = fsc
        fn[c] = fnt
        f[j, 0] += fx
        f[j, 1] += fy
        f[i, 0] -= fx
        f[i, 1] -= fy
        ti = -ai * fsc
        tj = -aj * fsc
        if mr is not None:
            mc = rolling_moment(mr[c], ri, rj, kn, ks_kn, kr_beta, kr_const, eta, omega[i], omega[j], dt,
                                fn_el)
            mr[c] = mc
            tj += mc
            ti -= mc
        torque[i] += ti
        torque[j] += tj
        sxx += fx * lx
        sxy += fx * ly
        syx += fy * lx
        syy += fy * ly
        if want_fsum:
            fsum += np.sqrt(fx * fx + fy * fy)
        nact += 1
    out[0] = sxx
    out[1] = sxy
    out[2] = syx
    out[3] = syy
    out[4] = fsum
    out[5] = nact
    out[6] += broken
