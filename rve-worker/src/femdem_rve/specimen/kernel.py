"""Step loop of a bounded specimen: discs, cohesive bonds, frictional contacts, segment walls.

The disc-disc law is the periodic cell's, called pair by pair:
:func:`femdem_rve.contact_law.pair_force` (linear springs, Mohr-Coulomb slider, bonds with
cohesion and tensile resistance, normal dashpot), in absolute coordinates, with the bond's
equilibrium length ``d0`` passed as the distance of zero force (YADE CPM's reference
length; the centre distance when the bond was created), so a bond's normal force is
``F_n = kn (d0 - d)``.  An unbonded contact uses the geometric overlap
``delta = R_i + R_j - d`` and carries no tension.  The disc-wall contact (below) is the
same law on a disc-segment geometry.

* disc-disc ``kn = E 2 Ri Rj / (Ri + Rj)``, ``ks = ks_kn kn`` [N/m per m];
* disc-wall ``kn = E 2 R`` (the limit of the disc-disc formula for ``Rj -> inf``),
  same ``ks_kn`` and dashpot, friction ``tan_mu_wall``; walls are never bonded;
* bond strengths (per bond, precomputed): ``F_n,min = t 2 min(Ri, Rj) 1 m``,
  ``F_s,max = c 2 min(Ri, Rj) 1 m``; a bond breaks for good when ``F_n < -F_n,min``
  or ``|F_s| > F_s,max + F_n tan mu``; its pair then becomes an ordinary frictional
  contact (tangential history restarts at zero);
* optional rolling resistance (contact moments, ``roll = (beta, kr, eta)``): the periodic
  cell's law, :func:`femdem_rve.contact_law.rolling_moment` (``M <- M - kr (omega_j - omega_i)
  dt``, ``|M| <= eta R_eff F_n,el``), on bonds and frictional contacts (not on walls); the
  moment is history per bond (``bmr``) and per contact (``cmr``, carried over rebuilds like
  the shear force), reset when a bond breaks or a contact opens; ``roll = None`` compiles the
  moment-free specialisation;
* optional bond softening (``soft = r``, :func:`femdem_rve.contact_law.softening_bond`):
  past its strength a bond softens linearly over ``r`` times its elastic limit
  displacement, damaged (history ``bkappa``), and is removed when fully softened;
  ``soft = None`` compiles the brittle specialisation (the branch is pruned);
* walls are segments ``[x1, y1, x2, y2]`` moving with a prescribed velocity; a disc
  may be *clamped* to a wall (``clamp[i] = w``): it moves with the wall and does not
  rotate, and the contact forces it receives are added to the wall's reaction;
* leapfrog ``v += (f - alpha |f| sign v) / m dt``, ``x += v dt``.

All hot loops are ``@njit(cache=True, nogil=True)``; sums in fixed order (deterministic).
Numba's cache is keyed on this file's own content: a change in
:mod:`femdem_rve.contact_law` alone leaves the cached loop with the old pair law compiled
in, so change this file too (or delete its ``__pycache__``) when the pair law changes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..contact_law import pair_force
from ..contact_parts import (
    coulomb_slider,
    dashpot,
    normal_spring,
    normal_stiffness,
    rolling_moment,
    tangential_spring,
    tangential_stiffness,
    wall_normal_stiffness,
)
from ..kernel_bundles import Bond, PairBodies, PairKinematics, PairLaw
from ..kernel_slots import SPEC_BROKEN, SPEC_M, SPEC_NEEDED, SPEC_REBUILDS, SPEC_STEP

__all__ = ["run_specimen_loop", "REC_COLS"]

REC_COLS = ("step", "time", "y_bottom", "y_top", "F_bottom", "F_top", "kinetic", "broken")


@njit(cache=True, nogil=True)
def _find(keys, key):
    """Index of ``key`` in the sorted ``keys``, or -1."""
    lo = 0
    hi = keys.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if keys[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo if (lo < keys.shape[0] and keys[lo] == key) else -1


@njit(cache=True, nogil=True)
def _candidate_keys(x, radius, skin, bkey, balive, keys):
    """Keys ``i n + j`` (i < j) of the disc pairs within ``Ri + Rj + skin`` that no alive bond holds,
    written to ``keys`` while they fit (in sweep order, unsorted); returns their count (larger than
    ``keys``' size when they do not fit)."""
    n = x.shape[0]
    cap = keys.shape[0]
    order = np.argsort(x[:, 0] - radius)
    nk = 0
    for a in range(n):
        i = order[a]
        hi = x[i, 0] + radius[i] + skin
        for b in range(a + 1, n):
            j = order[b]
            if x[j, 0] - radius[j] > hi:
                break
            dx = x[j, 0] - x[i, 0]
            dy = x[j, 1] - x[i, 1]
            cut = radius[i] + radius[j] + skin
            if dx * dx + dy * dy < cut * cut:
                p = min(i, j)
                q = max(i, j)
                k = np.int64(p) * n + q
                b = _find(bkey, k)
                if b >= 0 and balive[b] != 0:
                    continue  # an alive bond handles this pair
                if nk < cap:
                    keys[nk] = k
                nk += 1
    return nk


@njit(cache=True, nogil=True)
def _carry_history(keys, n, old_key, old_fs, old_mr, ci, cj, cfs, cmr):
    """Write the sorted ``keys`` as the pairs ``ci, cj`` and carry the tangential force and rolling
    moment of the pairs also in the old sorted list ``old_key`` (``old_fs``, ``old_mr``; 0 for a new
    pair) into ``cfs``, ``cmr``."""
    m = old_key.shape[0]
    o = 0
    for c in range(keys.shape[0]):
        k = keys[c]
        ci[c] = k // n
        cj[c] = k % n
        while o < m and old_key[o] < k:
            o += 1
        same = o < m and old_key[o] == k
        cfs[c] = old_fs[o] if same else 0.0
        cmr[c] = old_mr[o] if same else 0.0


@njit(cache=True, nogil=True)
def _rebuild(x, radius, skin, bkey, balive, ci, cj, cfs, cmr, m, x_build):
    """New frictional-contact list (pairs within ``Ri + Rj + skin``, alive bonds excluded),
    tangential force and rolling moment history carried over by key; returns the new count or
    ``-needed``."""
    n = x.shape[0]
    cap = ci.shape[0]
    old_key = np.empty(m, np.int64)
    for c in range(m):
        old_key[c] = np.int64(ci[c]) * n + cj[c]
    old_fs = cfs[:m].copy()
    old_mr = cmr[:m].copy()
    keys = np.empty(cap, np.int64)
    nk = _candidate_keys(x, radius, skin, bkey, balive, keys)
    if nk > cap:
        return -nk
    keys = np.sort(keys[:nk])
    _carry_history(keys, n, old_key, old_fs, old_mr, ci, cj, cfs, cmr)
    for i in range(n):
        x_build[i, 0] = x[i, 0]
        x_build[i, 1] = x[i, 1]
    return nk


@njit(cache=True, nogil=True)
def _pair(i, j, discs, f, torque, d0, pl, bond, fsh, mr, dt, zeta, soft, roll):
    """Force of one disc-disc interaction by :func:`femdem_rve.contact_law.pair_force`
    (absolute coordinates: branch ``x_j - x_i``, relative displacement ``(v_j - v_i) dt``), added
    to ``f`` and ``torque``; ``d0`` the bond's equilibrium length [m] (used when
    ``bond.is_bonded``), ``pl`` the :data:`~femdem_rve.kernel_bundles.PairLaw`, ``bond`` the
    :data:`~femdem_rve.kernel_bundles.Bond`, ``fsh`` the previous tangential force [N/m], ``mr`` the
    previous rolling moment [N m/m]; returns ``(fs_new, fn, state, kappa, m_new)`` with state 0 = no
    contact, 1 = active, 2 = bond broken in tension, 3 = in shear (a bond broken in shear with
    ``d < d0`` still acts this step as a frictional contact, as in the periodic cell), ``kappa`` the
    bond's new damage history (``soft``: see :func:`femdem_rve.contact_law.pair_force`), ``m_new``
    the rolling moment (:func:`femdem_rve.contact_parts.rolling_moment` with ``roll`` a
    :data:`~femdem_rve.kernel_bundles.RollingLaw`; 0 when ``roll`` is None or the pair is inactive)."""
    x = discs.x
    v = discs.v
    omega = discs.omega
    radius = discs.radius
    mass = discs.mass
    lx = x[j, 0] - x[i, 0]
    ly = x[j, 1] - x[i, 1]
    ri = radius[i]
    rj = radius[j]
    if bond.is_bonded:
        d_eq = d0
    else:
        d_eq = ri + rj
        if lx * lx + ly * ly >= d_eq * d_eq:
            return 0.0, 0.0, 0, bond.kappa, 0.0
    kin = PairKinematics(lx, ly, (v[j, 0] - v[i, 0]) * dt, (v[j, 1] - v[i, 1]) * dt, 0.0, omega[i], omega[j])
    bodies = PairBodies(ri, rj, mass[i], mass[j], d_eq)
    r = pair_force(kin, bodies, pl, bond, fsh, dt, zeta, soft)
    brk = r.broken
    if not r.active:
        return 0.0, 0.0, 1 + brk if brk else 0, r.kappa, 0.0
    fsc = r.fs
    f[j, 0] += r.fx
    f[j, 1] += r.fy
    f[i, 0] -= r.fx
    f[i, 1] -= r.fy
    torque[i] -= r.ai * fsc
    torque[j] -= r.aj * fsc
    mc = 0.0
    if roll is not None:
        mc = rolling_moment(mr, bodies, kin, pl, roll, dt, r.fn_el)
        torque[j] += mc
        torque[i] -= mc
    return fsc, r.fn, 1 + brk, r.kappa, mc


@njit(cache=True, nogil=True)
def _walls(discs, walls, law, dt, f, torque, wforce):
    """Disc-wall contacts (the parts of :mod:`femdem_rve.contact_parts` on a disc-segment geometry:
    ``kn = 2 E R``, tangential spring, dashpot, Coulomb slider with ``tan_mu_w``), added to ``f``,
    ``torque`` and the walls' reactions ``wforce`` (nw, 2) [N/m]; clamped discs are skipped."""
    x = discs.x
    v = discs.v
    omega = discs.omega
    radius = discs.radius
    mass = discs.mass
    wseg = walls.seg
    wvel = walls.vel
    wfs = walls.fs
    clamp = walls.clamp
    e_mod = law.e_mod
    ks_kn = law.ks_kn
    tan_mu_w = law.tan_mu_w
    zeta = law.zeta
    n = x.shape[0]
    nw = wseg.shape[0]
    for i in range(n):
        if clamp[i] >= 0:
            continue
        r = radius[i]
        for w in range(nw):
            x1 = wseg[w, 0]
            y1 = wseg[w, 1]
            ex = wseg[w, 2] - x1
            ey = wseg[w, 3] - y1
            t = ((x[i, 0] - x1) * ex + (x[i, 1] - y1) * ey) / (ex * ex + ey * ey)
            t = min(max(t, 0.0), 1.0)
            lx = x1 + t * ex - x[i, 0]  # from the disc centre to the wall point
            ly = y1 + t * ey - x[i, 1]
            d2 = lx * lx + ly * ly
            if d2 >= r * r:
                wfs[i, w] = 0.0
                continue
            d = np.sqrt(d2)
            nx = lx / d
            ny = ly / d
            tx = -ny
            ty = nx
            kn = wall_normal_stiffness(e_mod, r)
            fn_el = normal_spring(kn, r - d)
            dvx = wvel[w, 0] - v[i, 0]
            dvy = wvel[w, 1] - v[i, 1]
            dut = (dvx * tx + dvy * ty - omega[i] * d) * dt
            fsc = tangential_spring(wfs[i, w], tangential_stiffness(kn, ks_kn), dut)
            fnt = fn_el
            if zeta > 0.0:
                fnt -= dashpot(zeta, mass[i], kn, dvx * nx + dvy * ny)
            fsc = coulomb_slider(fsc, max(fn_el * tan_mu_w, 0.0))
            wfs[i, w] = fsc
            fx = fnt * nx + fsc * tx
            fy = fnt * ny + fsc * ty
            f[i, 0] -= fx
            f[i, 1] -= fy
            torque[i] -= d * fsc
            wforce[w, 0] += fx
            wforce[w, 1] += fy


@njit(cache=True, nogil=True)
def _bond_kappa(soft, kappa, b):
    """Damage history of bond ``b`` (0 for brittle bonds, ``soft`` None)."""
    if soft is not None:
        return kappa[b]
    return 0.0


@njit(cache=True, nogil=True)
def _set_kappa(soft, kappa, b, value):
    if soft is not None:
        kappa[b] = value


@njit(cache=True, nogil=True)
def _set_moment(roll, mr, c, value):
    """Store a rolling moment history entry (``roll`` None: no moments, nothing stored)."""
    if roll is not None:
        mr[c] = value


@njit(cache=True, nogil=True)
def _bond_forces(discs, bonds, law, dt, step, f, torque, counters):
    """Forces of the alive bonds added to ``f`` and ``torque``; a bond that breaks is marked (``alive``,
    ``break_step``, forces and moment zeroed, ``counters[SPEC_BROKEN]``).  Returns True when one broke
    (the contact list needs a rebuild)."""
    bi = bonds.bi
    bj = bonds.bj
    bfs = bonds.fs
    bfn = bonds.fn
    balive = bonds.alive
    bd0 = bonds.d0
    bkn = bonds.kn
    bfnmin = bonds.fn_min
    bfsmax = bonds.fs_max
    bbreak = bonds.break_step
    bkappa = bonds.kappa
    bmr = bonds.mr
    ks_kn = law.ks_kn
    tan_mu = law.tan_mu
    zeta = law.zeta
    soft = law.soft
    roll = law.roll
    broke = False
    for b in range(bi.shape[0]):
        if balive[b] == 0:
            continue
        bond = Bond(True, bfnmin[b], bfsmax[b], _bond_kappa(soft, bkappa, b))
        fsn, fnn, st, kap, mc = _pair(
            bi[b],
            bj[b],
            discs,
            f,
            torque,
            bd0[b],
            PairLaw(bkn[b], ks_kn, tan_mu),
            bond,
            bfs[b],
            bmr[b],
            dt,
            zeta,
            soft,
            roll,
        )
        _set_kappa(soft, bkappa, b, kap)
        if st >= 2:
            balive[b] = 0
            bbreak[b] = step if st == 2 else -(step + 2)
            bfs[b] = 0.0
            bfn[b] = 0.0
            _set_moment(roll, bmr, b, 0.0)
            counters[SPEC_BROKEN] += 1
            broke = True
        else:
            bfs[b] = fsn
            bfn[b] = fnn
            _set_moment(roll, bmr, b, mc)
    return broke


@njit(cache=True, nogil=True)
def _contact_forces(discs, contacts, m, law, dt, f, torque):
    """Forces of the first ``m`` frictional contacts added to ``f`` and ``torque``; their tangential
    force, normal force and rolling moment updated."""
    radius = discs.radius
    ci = contacts.ci
    cj = contacts.cj
    cfs = contacts.fs
    cfn = contacts.fn
    cmr = contacts.mr
    e_mod = law.e_mod
    ks_kn = law.ks_kn
    tan_mu = law.tan_mu
    zeta = law.zeta
    roll = law.roll
    for c in range(m):
        i = ci[c]
        j = cj[c]
        kn = normal_stiffness(e_mod, radius[i], radius[j])
        fsn, fnn, st, _, mc = _pair(
            i,
            j,
            discs,
            f,
            torque,
            0.0,
            PairLaw(kn, ks_kn, tan_mu),
            Bond(False, 0.0, 0.0, 0.0),
            cfs[c],
            cmr[c],
            dt,
            zeta,
            None,
            roll,
        )
        cfs[c] = fsn
        cfn[c] = fnn
        _set_moment(roll, cmr, c, mc)


@njit(cache=True, nogil=True)
def _move_discs(discs, walls, alpha, dt, f, torque, wforce):
    """One explicit step of the discs: clamped discs follow their wall (the clamp forces added to the
    wall reaction ``wforce``; with ``walls.slide`` free in x), free discs under ``f``, ``torque`` with
    local damping ``alpha``.  Returns the kinetic energy [J/m] and the largest squared displacement
    since the last rebuild [m^2]."""
    x = discs.x
    v = discs.v
    omega = discs.omega
    mass = discs.mass
    inertia = discs.inertia
    x_build = discs.x_build
    wvel = walls.vel
    clamp = walls.clamp
    slide = walls.slide
    ke = 0.0
    dmax = 0.0
    for i in range(x.shape[0]):
        w = clamp[i]
        if w >= 0:
            wforce[w, 0] += f[i, 0]
            wforce[w, 1] += f[i, 1]
            if slide:
                # lubricated platen: glued in y, free to slide in x (no rotation)
                wforce[w, 0] -= f[i, 0]
                v[i, 0] += f[i, 0] / mass[i] * dt
            else:
                v[i, 0] = wvel[w, 0]
            v[i, 1] = wvel[w, 1]
            omega[i] = 0.0
        else:
            fx = f[i, 0]
            fy = f[i, 1]
            tq = torque[i]
            if alpha > 0.0:
                fx -= alpha * abs(fx) * np.sign(v[i, 0])
                fy -= alpha * abs(fy) * np.sign(v[i, 1])
                tq -= alpha * abs(tq) * np.sign(omega[i])
            v[i, 0] += fx / mass[i] * dt
            v[i, 1] += fy / mass[i] * dt
            omega[i] += tq / inertia[i] * dt
        x[i, 0] += v[i, 0] * dt
        x[i, 1] += v[i, 1] * dt
        ke += 0.5 * mass[i] * (v[i, 0] ** 2 + v[i, 1] ** 2) + 0.5 * inertia[i] * omega[i] ** 2
        dx = x[i, 0] - x_build[i, 0]
        dy = x[i, 1] - x_build[i, 1]
        dmax = max(dmax, dx * dx + dy * dy)
    return ke, dmax


@njit(cache=True, nogil=True)
def _move_walls(wseg, wvel, dt):
    """Move the wall segments ``wseg`` (nw, 4) [m] by their velocity ``wvel`` (nw, 2) [m/s] over ``dt``."""
    for w in range(wseg.shape[0]):
        wseg[w, 0] += wvel[w, 0] * dt
        wseg[w, 2] += wvel[w, 0] * dt
        wseg[w, 1] += wvel[w, 1] * dt
        wseg[w, 3] += wvel[w, 1] * dt


@njit(cache=True, nogil=True)
def _record(rec, nrow, step, dt, wseg, wforce, ke, broken):
    """Row ``nrow`` of ``rec`` (``REC_COLS``) after ``step`` steps: time, the walls' y and their
    reactions' y component (bottom, top; 0 without that wall), kinetic energy, broken bonds."""
    nw = wseg.shape[0]
    rec[nrow, 0] = step
    rec[nrow, 1] = step * dt
    rec[nrow, 2] = wseg[0, 1] if nw > 0 else 0.0
    rec[nrow, 3] = wseg[1, 1] if nw > 1 else 0.0
    rec[nrow, 4] = wforce[0, 1] if nw > 0 else 0.0
    rec[nrow, 5] = wforce[1, 1] if nw > 1 else 0.0
    rec[nrow, 6] = ke
    rec[nrow, 7] = broken


@njit(cache=True, nogil=True)
def run_specimen_loop(discs, bonds, contacts, walls, law, run, counters):
    """Run ``run.n_steps`` explicit steps; everything updated in place.

    Parameters
    ----------
    discs : :data:`~femdem_rve.kernel_bundles.SpecimenDiscs` (``x, v`` (n, 2) [m], [m/s], ``omega``
        (n,) [rad/s], ``radius, mass, inertia`` (n,) [m], [kg/m], [kg m^2/m], ``x_build`` (n, 2)).
    bonds : :data:`~femdem_rve.kernel_bundles.Bonds` (nb,): i < j, key ``i n + j`` sorted; ``d0``,
        ``kn`` equilibrium length [m] and kn [N/m/m]; strengths ``fn_min, fs_max`` [N/m]; forces
        ``fs, fn`` [N/m] (updated); ``alive`` uint8; ``break_step`` int64 step of failure (``-1``
        intact, ``step`` in tension, ``-(step + 2)`` in shear); ``kappa`` damage history of softening
        bonds [-] (updated; read only when ``law.soft`` is not None); ``mr`` rolling moments [N m/m]
        (updated; used only when ``law.roll`` is not None).
    contacts : :data:`~femdem_rve.kernel_bundles.FrictionalContacts` (cap,) (``mr`` their rolling
        moments).
    walls : :data:`~femdem_rve.kernel_bundles.Walls`: ``seg`` (nw, 4) [m], moved by ``vel`` (nw, 2)
        [m/s]; ``fs`` (n, nw) wall shear history; ``clamp`` (n,) int64 wall index or -1; ``slide``
        True to let clamped discs move freely in x.
    law : :data:`~femdem_rve.kernel_bundles.SpecimenLaw`: ``e_mod`` [Pa], ``ks_kn``, ``tan_mu``,
        ``tan_mu_w`` [-], ``zeta`` [-] (0 = off), ``alpha`` [-] (0 = off), ``soft`` softening ratio
        ``w_c / u0`` [-] or None (brittle bonds), ``roll`` a :data:`~femdem_rve.kernel_bundles.RollingLaw`
        or None (no contact moments).
    run : :data:`~femdem_rve.kernel_bundles.SpecimenRun`: ``dt`` [s], ``skin`` [m], ``n_steps``;
        ``rec`` (R, 8) rows ``REC_COLS`` every ``record_every`` steps (forces are the wall reactions
        [N/m], y components); ``force_rebuild`` rebuild the contact list first.
    counters : int64 (SPEC_N_COUNTERS,), slots of :mod:`femdem_rve.kernel_slots` ``SPEC_STEP, SPEC_M,
        SPEC_REBUILDS, SPEC_BROKEN, SPEC_NEEDED, SPEC_OVERFLOW``.

    Returns
    -------
    rows written to ``rec``, or ``-1`` on contact-buffer overflow (``counters[SPEC_NEEDED]`` holds
    the size needed; grow and call again).
    """
    x = discs.x
    radius = discs.radius
    x_build = discs.x_build
    wseg = walls.seg
    dt = run.dt
    skin = run.skin
    record_every = run.record_every
    rec = run.rec
    n = x.shape[0]
    nw = wseg.shape[0]
    f = np.zeros((n, 2))
    torque = np.zeros(n)
    wforce = np.zeros((nw, 2))
    nrow = 0
    m = counters[SPEC_M]
    need = run.force_rebuild
    for _ in range(run.n_steps):
        if need:
            mn = _rebuild(
                x, radius, skin, bonds.key, bonds.alive, contacts.ci, contacts.cj, contacts.fs, contacts.mr, m, x_build
            )
            if mn < 0:
                counters[SPEC_NEEDED] = -mn
                counters[SPEC_M] = m
                return -1
            m = mn
            counters[SPEC_REBUILDS] += 1
            need = False
        f[:, :] = 0.0
        torque[:] = 0.0
        wforce[:, :] = 0.0
        if _bond_forces(discs, bonds, law, dt, counters[SPEC_STEP], f, torque, counters):
            need = True
        _contact_forces(discs, contacts, m, law, dt, f, torque)
        _walls(discs, walls, law, dt, f, torque, wforce)
        ke, dmax = _move_discs(discs, walls, law.alpha, dt, f, torque, wforce)
        _move_walls(wseg, walls.vel, dt)
        if 2.0 * np.sqrt(dmax) > skin:
            need = True
        counters[SPEC_STEP] += 1
        if record_every > 0 and counters[SPEC_STEP] % record_every == 0 and nrow < rec.shape[0]:
            _record(rec, nrow, counters[SPEC_STEP], dt, wseg, wforce, ke, counters[SPEC_BROKEN])
            nrow += 1
    counters[SPEC_M] = m
    return nrow
