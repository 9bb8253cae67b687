"""Uniaxial compression / tension of a bounded specimen between rigid platens.

Set-up
------
* compression (``grip = "wall"``): platens are frictional walls (same springs as the
  disc-disc contacts, ``kn = E 2R``, unbonded) placed on the lowest and highest disc;
  the bottom platen is fixed, the top one moves down at ``velocity``;
* compression, default (``grip = "clamp-slide"``): the end layers (centres within
  ``clamp_depth`` of the ends) follow the platen vertically and slide freely
  horizontally without rotating: a lubricated platen with perfect seating (the RSA
  boundary is rough, a flat wall would first crush the one highest disc);
* tension (``grip = "clamp"``): the discs whose centres lie within ``clamp_depth`` of
  the bottom / top of the specimen are clamped to the platen (they move with it
  without rotating: glued end layers, "boundary layers moving with the platen"); the
  top platen moves up at ``velocity``.

Optional lateral strain control (``control = "lateral"``, compression): the top platen's speed is
set every few steps by a servo on the specimen's lateral strain (:func:`run_uniaxial`).

Platen force [N/m] = contact forces on the wall plus the reactions of the clamped
discs; stress = (F_top - F_bottom) / 2 / width [Pa], compression positive; strain =
platen displacement / initial height [-], shortening positive.

Time step: ``dt = dt_safety min_i sqrt(m_i / (E 2 R_i)) (sqrt(1 + zeta^2) - zeta)``
(the stiffest spring a disc meets is a wall's).  ``mass_scale`` multiplies all masses
(and so ``dt`` by its square root); in the dynamic mode this is equivalent to a run at
``velocity sqrt(mass_scale)`` with the true masses, since the dimensionless loading rate
is ``v sqrt(rho / E)``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from femdem_protocol import detmath
from femdem_protocol.contact_scales import normal_stiffness

from ..integrate import wall_spring_dt
from ..kernel_bundles import Bonds, FrictionalContacts, RollingLaw, SpecimenDiscs, SpecimenLaw, SpecimenRun, Walls
from ..kernel_slots import SPEC_M, SPEC_N_COUNTERS, SPEC_NEEDED, SPEC_STEP
from ..params import DemParams
from .geometry import polygon_area
from .kernel import REC_COLS, run_specimen_loop
from .packing import bond_pairs, compact_in_polygon, fill_polygon, remove_unbonded

__all__ = [
    "Specimen",
    "prepare_specimen",
    "lateral_gauge",
    "specimen_dt",
    "scale_stresses",
    "jamming_fraction_estimate",
    "run_uniaxial",
    "UniaxialResult",
    "broken_bond_orientation",
    "failure_step",
    "broken_by",
]


@dataclass
class Specimen:
    """A prepared specimen: discs (n) and bonds (nb), SI units, per metre thickness.

    Attributes
    ----------
    poly : (k, 2) outline [m]; x : (n, 2) centres [m]; radius : (n,) [m];
    bonds : (nb, 2) int32 pairs i < j; d0 : (nb,) equilibrium lengths [m];
    width : loaded cross-section width [m] (the neck of a dog-bone); info : provenance.
    """

    poly: np.ndarray
    x: np.ndarray
    radius: np.ndarray
    bonds: np.ndarray
    d0: np.ndarray
    width: float
    info: dict = field(default_factory=dict)


def prepare_specimen(
    poly: np.ndarray,
    d_min: float,
    d_max: float,
    area_fraction: float,
    gamma: float,
    seed: int,
    width: float,
    sieve=None,
    packing: str = "dense",
    dense_fraction: float | None = None,
) -> Specimen:
    """Fill ``poly`` with discs, bond pairs with ``d < gamma (Ri + Rj)`` and drop unbonded discs
    (see :mod:`femdem_rve.specimen.packing`).

    packing : ``"rsa"``: random sequential addition to ``area_fraction`` (loose, no contacts);
        ``"dense"``: diameters drawn for ``dense_fraction`` of the area, scaled down by
        ``sqrt(area_fraction / dense_fraction)``, placed by RSA at ``area_fraction``, then grown
        by a common factor to jamming (:func:`compact_in_polygon`), so that the final diameters
        span about ``d_min`` to ``d_max`` and the bonds sit on (near-)contacts.
    dense_fraction : expected jamming fraction [-]; default :func:`jamming_fraction_estimate`
        (a wrong guess only shifts the final diameters by ``sqrt(actual / guess)``).
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    if packing == "dense":
        kappa = math.sqrt(area_fraction / (dense_fraction or jamming_fraction_estimate(d_min, d_max)))
        sv = sieve
        if sieve is not None and not isinstance(sieve, str):
            sv = [(kappa * dd, pp) for dd, pp in sieve]
        x, r, info = fill_polygon(poly, kappa * d_min, kappa * d_max, area_fraction, rng, sv)
        x, r, cinfo = compact_in_polygon(poly, x, r)
        info.update(
            packing="dense",
            rsa_area_fraction=info.pop("area_fraction"),
            **cinfo,
            jammed_area_fraction=float(np.pi * np.sum(r**2) / polygon_area(poly)),
        )
    elif packing == "rsa":
        x, r, info = fill_polygon(poly, d_min, d_max, area_fraction, rng, sieve)
        info["packing"] = "rsa"
    else:
        raise ValueError(f"packing: must be 'dense' or 'rsa', got {packing!r}")
    pairs = bond_pairs(x, r, gamma)
    x, r, pairs, removed = remove_unbonded(x, r, pairs)
    key = pairs[:, 0].astype(np.int64) * len(r) + pairs[:, 1]
    pairs = pairs[np.argsort(key, kind="stable")]
    d0 = np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1)
    area = polygon_area(poly)
    d = 2 * r
    order = np.argsort(d)
    cm = np.cumsum(d[order] ** 2) / np.sum(d**2)
    info.update(
        removed_unbonded=removed,
        n=len(r),
        bonds=len(pairs),
        bond_coordination=2.0 * len(pairs) / len(r),
        gamma=gamma,
        area_fraction_final=float(np.pi * np.sum(r**2) / area),
        d50_mass=float(d[order][np.searchsorted(cm, 0.5)]),
        d50_number=float(np.median(d)),
        d_min_final=float(d.min()),
        d_max_final=float(d.max()),
        prepare_s=time.perf_counter() - t0,
    )
    return Specimen(poly, x, r, pairs.astype(np.int32), d0, width, info)


def jamming_fraction_estimate(d_min: float, d_max: float) -> float:
    """Area fraction [-] at which our frictionless Fuller-graded discs jam in a specimen outline,
    interpolated in ``log2(d_max / d_min)`` between our measurements (0.836 at 2-16 mm, 0.891 at
    0.5-16 mm, 10 x 10 cm square), clipped to [0.82, 0.90]."""
    return float(min(0.90, max(0.82, 0.836 + 0.0275 * detmath.log2(d_max / d_min / 8.0))))


def scale_stresses(params: DemParams, factor: float) -> DemParams:
    """``params`` with the contact modulus, the bond strengths and the density (and a constant
    ``kn`` or rolling stiffness ``kr``) multiplied by ``factor``: forces and masses scale alike, so
    the motion (and ``dt``) is unchanged and every stress is ``factor`` times the unscaled one
    (exact similarity of the model)."""
    if factor == 1.0:
        return params
    return dataclasses.replace(
        params,
        E=params.E * factor,
        cohesion_Pa=params.cohesion_Pa * factor,
        tensile_Pa=params.tensile_Pa * factor,
        density=params.density * factor,
        kn=None if params.kn is None else params.kn * factor,
        kr=None if params.kr is None else params.kr * factor,
    )


def specimen_dt(radius: np.ndarray, mass: np.ndarray, params: DemParams) -> float:
    """Explicit step [s] (see module docstring)."""
    dtc = wall_spring_dt(radius, mass, params.E)
    if params.viscous and params.viscous_zeta > 0:
        z = params.viscous_zeta
        dtc *= math.sqrt(1 + z * z) - z
    return params.dt_safety * dtc


@dataclass
class UniaxialResult:
    """Curve and final state of a uniaxial test.

    Attributes
    ----------
    strain, stress : (R,) platen strain [-] and stress [Pa], compression positive
        (a tension test has negative values of both); step : (R,) step of each record.
    kinetic : (R,) kinetic energy [J/m]; broken : (R,) broken bonds [-].
    x : (n, 2) final centres [m]; radius (n,); bonds (nb, 2); alive (nb,) bool;
    break_step : (nb,) step of failure (-1 intact); break_mode : (nb,) 0 intact,
    1 tension, 2 shear; dt [s]; steps; wall_s; contacts : (m, 2) frictional pairs.
    bond_kappa : (nb,) damage history of softening bonds [-] (``kappa <= 1`` undamaged,
    integrity ``femdem_rve.contact_law.bond_integrity``), None for brittle bonds.
    bond_moment, contact_moment : (nb,), (m,) rolling moments [N m/m] of the bonds and the
    frictional contacts (``params.moments``), None without contact moments.
    """

    strain: np.ndarray
    stress: np.ndarray
    step: np.ndarray
    kinetic: np.ndarray
    broken: np.ndarray
    x: np.ndarray
    radius: np.ndarray
    bonds: np.ndarray
    alive: np.ndarray
    break_step: np.ndarray
    break_mode: np.ndarray
    contacts: np.ndarray
    contact_fn: np.ndarray
    bond_fn: np.ndarray
    dt: float
    steps: int
    wall_s: float
    snapshots: list = field(default_factory=list)
    bond_kappa: np.ndarray | None = None
    bond_moment: np.ndarray | None = None
    contact_moment: np.ndarray | None = None
    lateral_strain: np.ndarray | None = None
    platen_velocity: np.ndarray | None = None


def lateral_gauge(x0: np.ndarray, clamp: np.ndarray, band: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Lateral gauge of a compression specimen from the initial centres ``x0`` (n, 2) [m]: the free
    (``clamp == -1``) discs whose centres lie within ``band`` [m] of the leftmost / rightmost centre.
    Returns the left and right index arrays and the gauge length [m] = the distance between the two
    bands' mean x.  The lateral strain is ``(mean_x(right) - mean_x(left)) / gauge - 1`` (expansion
    positive): a mean over a band, not an extreme disc, so one disc spalled off moves it by only
    its share."""
    free = clamp < 0
    left = np.nonzero(free & (x0[:, 0] < x0[:, 0].min() + band))[0]
    right = np.nonzero(free & (x0[:, 0] > x0[:, 0].max() - band))[0]
    if len(left) == 0 or len(right) == 0:
        raise ValueError(f"lateral_band: no free disc within {band!r} m of a lateral edge")
    gauge = float(x0[right, 0].mean() - x0[left, 0].mean())
    return left, right, gauge


def run_uniaxial(
    spec: Specimen,
    params: DemParams,
    *,
    mode: str,
    velocity: float,
    final_strain: float,
    grip: str | None = None,
    clamp_depth: float = 0.02,
    wall_friction_deg: float | None = None,
    mass_scale: float = 1.0,
    n_records: int = 400,
    stop_fraction: float | None = 0.2,
    snapshots: int = 0,
    progress=None,
    stress_scale: float = 1.0,
    softening: float | None = None,
    control: str = "velocity",
    lateral_rate: float | None = None,
    lateral_band: float = 0.02,
    lateral_tolerance: float = 1e-4,
    retract_velocity: float | None = None,
    servo_every: int = 20,
) -> UniaxialResult:
    """Drive the top platen at ``velocity`` [m/s] until ``final_strain`` [-], or (``control =
    "lateral"``) by a servo on the lateral strain.

    Parameters
    ----------
    mode : 'compression' (platens approach) or 'tension' (they separate).
    grip : 'wall' (frictional rigid platen, contacts only), 'clamp' (end layers glued to
        the platen) or 'clamp-slide' (end layers glued in y, free to slide in x: a
        lubricated platen); default clamp-slide in compression, clamp in tension.
    wall_friction_deg : platen friction angle [deg] (default: params.friction_deg).
    stop_fraction : stop early after the peak once |stress| fell below this fraction of
        the peak (None: run to ``final_strain``).
    snapshots : number of intermediate states kept (positions and alive bonds).
    stress_scale : factor on E, the bond strengths and the density (:func:`scale_stresses`).
    softening : bond softening ratio ``r = w_c / u0`` [-] (> 0): past its strength a bond
        softens linearly over ``r`` times its elastic limit displacement and is removed when
        fully softened (:func:`femdem_rve.contact_law.softening_bond`); None: brittle bonds.
        A ratio (not a length) keeps the ``stress_scale`` similarity exact.

    control : ``"velocity"`` (the platen at ``velocity``, the default) or ``"lateral"``
        (compression only; the laboratory's circumferential / lateral strain control of a
        brittle post-peak): every ``servo_every`` steps the top platen's speed is set to
        ``clip(velocity (lateral_rate t - eps_l) / lateral_tolerance, -retract_velocity, velocity)``
        (compression positive: the platen moves back when the specimen expanded ahead of the
        target), with ``eps_l`` the lateral strain of :func:`lateral_gauge` (bands ``lateral_band``
        [m] deep);
        the run lasts until the target ``lateral_rate t`` [-] reaches ``final_strain``.  The
        platen may slow down or move back: the curve may snap back (the axial strain decreases).
    lateral_rate : target lateral strain rate [1/s] (> 0) of ``control = "lateral"``.
    lateral_tolerance : lateral strain error [-] at which the servo saturates at ``velocity``.
    retract_velocity : largest backward platen speed [m/s] of the servo (default ``velocity``).
    servo_every : steps between servo updates (kernel calls) [-].

    Contact moments (rolling resistance) follow ``params.moments`` with ``params.rolling_beta``,
    ``params.kr`` and ``params.rolling_eta`` (the periodic cell's law,
    :func:`femdem_rve.contact_law.rolling_moment`, on bonds and frictional contacts); off
    (the default) compiles the moment-free kernel.
    """
    params = scale_stresses(params, stress_scale)
    if mode not in ("compression", "tension"):
        raise ValueError("mode must be 'compression' or 'tension'")
    if softening is not None and not (math.isfinite(softening) and softening > 0.0):
        raise ValueError(f"softening: must be a finite ratio > 0 (or None for brittle bonds), got {softening!r}")
    if control not in ("velocity", "lateral"):
        raise ValueError(f"control: must be 'velocity' or 'lateral', got {control!r}")
    lateral = control == "lateral"
    if lateral:
        if mode != "compression":
            raise ValueError("control: 'lateral' is implemented for mode='compression' only")
        retract_velocity = velocity if retract_velocity is None else retract_velocity
        for name, val in (
            ("lateral_rate", lateral_rate),
            ("lateral_band", lateral_band),
            ("lateral_tolerance", lateral_tolerance),
            ("retract_velocity", retract_velocity),
        ):
            if val is None or not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"{name}: must be a finite number > 0 with control='lateral', got {val!r}")
        if int(servo_every) < 1:
            raise ValueError(f"servo_every: must be >= 1, got {servo_every!r}")
    grip = grip or ("clamp-slide" if mode == "compression" else "clamp")
    x = spec.x.copy()
    r = spec.radius.copy()
    n = len(r)
    rho = params.density * mass_scale
    mass = rho * np.pi * r**2
    inertia = 0.5 * mass * r**2
    dt = specimen_dt(r, mass, params)
    v = np.zeros((n, 2))
    omega = np.zeros(n)
    bi = spec.bonds[:, 0].copy()
    bj = spec.bonds[:, 1].copy()
    bkey = bi.astype(np.int64) * n + bj
    rmin = np.minimum(r[bi], r[bj])
    bkn = normal_stiffness(params.E, r[bi], r[bj])
    on = params.bonds
    bfnmin = params.tensile_Pa * 2.0 * rmin if on else np.zeros(len(bi))
    bfsmax = params.cohesion_Pa * 2.0 * rmin if on else np.zeros(len(bi))
    nb = len(bi)
    bfs = np.zeros(nb)
    bfn = np.zeros(nb)
    balive = np.ones(nb, np.uint8) if on else np.zeros(nb, np.uint8)
    bbreak = -np.ones(nb, np.int64)
    bkappa = np.zeros(nb)
    soft = None if softening is None else float(softening)
    roll = None
    if params.moments:
        kr = 0.0 if params.kr is None else float(params.kr)
        for name, val in (("rolling_beta", params.rolling_beta), ("kr", kr), ("rolling_eta", params.rolling_eta)):
            if not (math.isfinite(val) and val >= 0.0):
                raise ValueError(f"{name}: must be finite and >= 0 with contact moments, got {val!r}")
        roll = RollingLaw(float(params.rolling_beta), kr, float(params.rolling_eta))
    bmr = np.zeros(nb)
    cap = 8 * n + 64
    ci = np.zeros(cap, np.int32)
    cj = np.zeros(cap, np.int32)
    cfs = np.zeros(cap)
    cfn = np.zeros(cap)
    cmr = np.zeros(cap)
    counters = np.zeros(SPEC_N_COUNTERS, np.int64)
    x_build = x.copy()
    ylo = float((x[:, 1] - r).min())
    yhi = float((x[:, 1] + r).max())
    height = yhi - ylo
    xl = float(spec.poly[:, 0].min()) - 0.5 * height
    xr = float(spec.poly[:, 0].max()) + 0.5 * height
    sgn = -1.0 if mode == "compression" else 1.0
    clamp = -np.ones(n, np.int64)
    if grip == "wall":
        wseg = np.array([[xr, ylo, xl, ylo], [xl, yhi, xr, yhi]], float)
    elif grip in ("clamp", "clamp-slide"):
        far = 10.0 * height
        wseg = np.array([[xr, ylo - far, xl, ylo - far], [xl, yhi + far, xr, yhi + far]], float)
        clamp[x[:, 1] < ylo + clamp_depth] = 0
        clamp[x[:, 1] > yhi - clamp_depth] = 1
    else:
        raise ValueError("grip must be 'wall', 'clamp' or 'clamp-slide'")
    slide = grip == "clamp-slide"
    gap0 = float(wseg[1, 1] - wseg[0, 1])
    wvel = np.array([[0.0, 0.0], [0.0, sgn * velocity]])
    wfs = np.zeros((n, 2))
    tan_mu = detmath.tan(detmath.radians(params.friction_deg))
    tan_w = detmath.tan(detmath.radians(params.friction_deg if wall_friction_deg is None else wall_friction_deg))
    zeta = params.viscous_zeta if params.viscous else 0.0
    alpha = params.local_alpha if params.local_damping else 0.0
    skin = params.skin_factor * float(r.min())
    if lateral:
        # servo update between kernel calls of servo_every steps; records on servo steps
        gl, gr, gauge = lateral_gauge(x, clamp, lateral_band)
        ke_ = int(servo_every)
        n_total = int(math.ceil(final_strain / (lateral_rate * dt)))
        rec_every = ke_ * max(1, n_total // n_records // ke_)
        chunk = ke_
        wvel[1, 1] = 0.0
        servo_log = {}  # step -> (lateral strain, platen speed)
    else:
        n_total = int(math.ceil(final_strain * height / (velocity * dt)))
        rec_every = max(1, n_total // n_records)
        chunk = rec_every * 10
    rows = []
    snaps = []
    snap_every = n_total // snapshots if snapshots else 0
    t0 = time.perf_counter()
    discs = SpecimenDiscs(x, v, omega, r, mass, inertia, x_build)
    bonds = Bonds(bi, bj, bkey, spec.d0, bkn, bfnmin, bfsmax, bfs, bfn, balive, bbreak, bkappa, bmr)
    walls = Walls(wseg, wvel, wfs, clamp, slide)
    law = SpecimenLaw(params.E, params.ks_kn, tan_mu, tan_w, zeta, alpha, soft, roll)
    first = True
    peak = 0.0
    done = 0
    while done < n_total:
        k = min(chunk, n_total - done)
        rec = np.zeros((k // rec_every + 1, len(REC_COLS)))
        while True:
            got = run_specimen_loop(
                discs,
                bonds,
                FrictionalContacts(ci, cj, cfs, cfn, cmr),
                walls,
                law,
                SpecimenRun(dt, skin, k, rec_every, rec, first),
                counters,
            )
            if got >= 0:
                break
            # contact buffer full at a rebuild (before that step ran): grow the buffers,
            # keeping the current list and its history, and resume with a forced rebuild;
            # the records of this partial chunk are dropped
            cap = int(counters[SPEC_NEEDED] * 1.5) + 64
            mm = int(counters[SPEC_M])
            grow = [np.zeros(cap, a.dtype) for a in (ci, cj, cfs, cfn, cmr)]
            for g, a in zip(grow, (ci, cj, cfs, cfn, cmr)):
                g[:mm] = a[:mm]
            ci, cj, cfs, cfn, cmr = grow
            k -= int(counters[SPEC_STEP]) - done
            done = int(counters[SPEC_STEP])
            first = True
        first = False
        done = int(counters[SPEC_STEP])
        if got:
            rows.append(rec[:got])
        if lateral:
            eps_l = float(x[gr, 0].mean() - x[gl, 0].mean()) / gauge - 1.0
            if done % rec_every == 0:
                servo_log[done] = (eps_l, sgn * float(wvel[1, 1]))
            err = (lateral_rate * done * dt - eps_l) / lateral_tolerance
            wvel[1, 1] = sgn * min(velocity, max(-retract_velocity, velocity * err))
        if got:
            allrec = np.concatenate(rows)
            s_all = 0.5 * (allrec[:, 5] - allrec[:, 4]) / spec.width  # compression positive
            s_now = float(s_all[-1])
            peak = max(peak, float(np.max(np.abs(s_all))))
            if progress is not None:
                progress(done / n_total, s_now)
            if (
                stop_fraction is not None
                and peak > 0
                and abs(s_all[-1]) < stop_fraction * peak
                and np.argmax(np.abs(s_all)) < len(s_all) - 5
            ):
                break
        if snap_every and done // snap_every > len(snaps):
            snaps.append(
                {
                    "x": x.copy(),
                    "alive": balive.astype(bool).copy(),
                    "step": done,
                    **({"kappa": bkappa.copy()} if soft is not None else {}),
                    **({"moment": bmr.copy()} if roll is not None else {}),
                }
            )
    wall = time.perf_counter() - t0
    recs = np.concatenate(rows) if rows else np.zeros((0, len(REC_COLS)))
    disp = (recs[:, 3] - recs[:, 2]) - gap0  # > 0 when the platens separate
    strain = -disp / height
    stress = 0.5 * (recs[:, 5] - recs[:, 4]) / spec.width
    mode_arr = np.where(bbreak == -1, 0, np.where(bbreak >= 0, 1, 2)).astype(np.int8)
    m = int(counters[SPEC_M])
    return UniaxialResult(
        strain=strain,
        stress=stress,
        step=recs[:, 0].astype(np.int64),
        kinetic=recs[:, 6],
        broken=recs[:, 7],
        x=x,
        radius=r,
        bonds=spec.bonds,
        alive=balive.astype(bool),
        break_step=np.where(bbreak >= 0, bbreak, np.where(bbreak == -1, -1, -bbreak - 2)),
        break_mode=mode_arr,
        contacts=np.column_stack([ci[:m], cj[:m]]),
        contact_fn=cfn[:m].copy(),
        bond_fn=bfn.copy(),
        dt=dt,
        steps=int(counters[SPEC_STEP]),
        wall_s=wall,
        snapshots=snaps,
        bond_kappa=bkappa if soft is not None else None,
        bond_moment=bmr if roll is not None else None,
        contact_moment=cmr[:m].copy() if roll is not None else None,
        **(_servo_columns(servo_log, recs[:, 0]) if lateral else {}),
    )


def _servo_columns(log: dict, steps: np.ndarray) -> dict:
    """``lateral_strain`` and ``platen_velocity`` columns at the record ``steps`` from the servo
    log (step -> (strain, speed) after that step, before the next servo update)."""
    got = np.array([log.get(int(k), (np.nan, np.nan)) for k in steps], float).reshape(-1, 2)
    return {"lateral_strain": got[:, 0], "platen_velocity": got[:, 1]}


def broken_bond_orientation(x: np.ndarray, bonds: np.ndarray, broken: np.ndarray) -> dict:
    """Orientation of the broken bonds' contact normals.

    Returns
    -------
    dict with ``nx2_broken`` = mean ``n_x^2`` over broken bonds (1: all normals
    horizontal = vertical cracks, 0: all vertical = horizontal cracks, 0.5 isotropic),
    ``nx2_all`` the same over all bonds (the fabric reference), ``count``.
    """
    d = x[bonds[:, 1]] - x[bonds[:, 0]]
    n = d / np.linalg.norm(d, axis=1)[:, None]
    nx2 = n[:, 0] ** 2
    b = np.asarray(broken, bool)
    return {
        "nx2_broken": float(nx2[b].mean()) if b.any() else float("nan"),
        "nx2_all": float(nx2.mean()),
        "count": int(b.sum()),
    }


def failure_step(res: UniaxialResult, drop: float = 0.8) -> int:
    """Step at failure: the first record after the peak where the stress magnitude fell
    below ``drop`` times the peak (the last step when it never did)."""
    s = np.abs(res.stress)
    if len(s) == 0:
        return res.steps
    i = int(np.argmax(s))
    after = np.nonzero(s[i:] < drop * s[i])[0]
    return int(res.step[i + after[0]]) if len(after) else res.steps


def broken_by(res: UniaxialResult, step: int) -> np.ndarray:
    """(nb,) bool: bonds broken at or before ``step``."""
    return (res.break_mode > 0) & (res.break_step <= step)
