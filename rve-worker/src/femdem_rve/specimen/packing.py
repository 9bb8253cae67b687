"""Disc packing inside a polygon and the initial bond network.

Preparation (documented choice)
-------------------------------
1. diameters are drawn from the sieve curve (:func:`femdem_rve.sieve.sample_diameters`,
   by mass, disc mass ~ d^2) until their total area reaches ``area_fraction`` times the
   polygon area; they are placed largest first by random sequential addition (RSA):
   random centres, rejected when the disc leaves the polygon or overlaps a placed disc
   (:func:`fill_polygon`); RSA stops near 0.55 and creates no contacts;
2. dense packing (:func:`compact_in_polygon`, ``packing="dense"`` of
   :func:`femdem_rve.specimen.prepare_specimen`): the RSA discs, drawn with diameters scaled
   down, grow by a common factor inside the outline's walls (frictionless DEM, damped) until
   they jam (about 0.84 of the area for 2-16 mm, 0.89 for 0.5-16 mm);
3. the discs are the aggregate and the cohesive bonds are the mortar: every pair of
   discs with centre distance ``d < gamma (R_i + R_j)`` (``gamma`` = interaction
   factor, YADE's ``interactionDetectionFactor``; ``gamma`` = 1 bonds exactly the contacts of
   the dense packing) receives a bond whose equilibrium length is that distance ``d0``
   (YADE CPM's reference length), so the packing starts stress-free;
4. discs left with no bond (rattlers, floaters in the gaps) are removed and reported.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..integrate import wall_spring_dt
from ..kernel_bundles import Bonds, FrictionalContacts, SpecimenDiscs, SpecimenLaw, SpecimenRun, Walls
from ..kernel_slots import SPEC_M, SPEC_N_COUNTERS, SPEC_NEEDED
from ..sieve import sample_diameters
from .geometry import inside_polygon, polygon_area
from .kernel import REC_COLS, run_specimen_loop

__all__ = ["fill_polygon", "compact_in_polygon", "bond_pairs", "remove_unbonded"]


@njit(cache=True, nogil=True)
def _overlaps(pos, radius, who, nxt, head, nx, cells, x, y, r):
    """True when a disc at ``(x, y)`` [m] of radius ``r`` [m] overlaps a placed disc listed in the grid
    cells ``cells = (ca, cb, cc, cd)`` (columns ca..cb, rows cc..cd; linked lists ``head``, ``nxt``,
    ``who`` of the placed discs' indices into ``pos``, ``radius``)."""
    ca, cb, cc, cd = cells
    for gx in range(ca, cb + 1):
        for gy in range(cc, cd + 1):
            e = head[gy * nx + gx]
            while e >= 0:
                j = who[e]
                dx = pos[j, 0] - x
                dy = pos[j, 1] - y
                rr = radius[j] + r
                if dx * dx + dy * dy < rr * rr:
                    return True
                e = nxt[e]
    return False


@njit(cache=True, nogil=True)
def _insert(i, who, nxt, head, used, nx, cells):
    """List disc ``i`` in the grid cells ``cells = (ca, cb, cc, cd)`` (entries from ``used`` on);
    returns the new number of entries used."""
    ca, cb, cc, cd = cells
    for gx in range(ca, cb + 1):
        for gy in range(cc, cd + 1):
            c = gy * nx + gx
            who[used] = i
            nxt[used] = head[c]
            head[c] = used
            used += 1
    return used


@njit(cache=True, nogil=True)
def _rsa(poly, radius, x0, y0, cs, nx, ny, seed, max_tries, pos, placed):
    """Random sequential addition in numba; ``pos`` (n, 2) and ``placed`` (n,) filled."""
    np.random.seed(seed)
    n = radius.shape[0]
    ncell = nx * ny
    cap = 64 * n + 16 * ncell
    head = -np.ones(ncell, np.int64)
    nxt = np.empty(cap, np.int64)
    who = np.empty(cap, np.int64)
    used = 0
    xmin = poly[:, 0].min()
    xmax = poly[:, 0].max()
    ymin = poly[:, 1].min()
    ymax = poly[:, 1].max()
    for i in range(n):
        r = radius[i]
        if xmax - xmin < 2 * r or ymax - ymin < 2 * r:
            continue
        for _ in range(max_tries):
            x = xmin + r + (xmax - xmin - 2 * r) * np.random.random()
            y = ymin + r + (ymax - ymin - 2 * r) * np.random.random()
            if not inside_polygon(poly, x, y, r):
                continue
            ca = max(int((x - r - x0) / cs), 0)
            cb = min(int((x + r - x0) / cs), nx - 1)
            cc = max(int((y - r - y0) / cs), 0)
            cd = min(int((y + r - y0) / cs), ny - 1)
            if _overlaps(pos, radius, who, nxt, head, nx, (ca, cb, cc, cd), x, y, r):
                continue
            if used + (cb - ca + 1) * (cd - cc + 1) > cap:
                return -1
            pos[i, 0] = x
            pos[i, 1] = y
            placed[i] = 1
            used = _insert(i, who, nxt, head, used, nx, (ca, cb, cc, cd))
            break
    return 0


def fill_polygon(
    poly: np.ndarray,
    d_min: float,
    d_max: float,
    area_fraction: float,
    rng: np.random.Generator,
    sieve=None,
    max_tries: int = 4000,
):
    """Discs inside ``poly`` at a target aggregate area fraction.

    Parameters
    ----------
    poly : (k, 2) polygon [m]; d_min, d_max : diameter range [m].
    area_fraction : target disc area / polygon area [-] (the paper: 0.55).
    rng : numpy Generator (deterministic for a seed); sieve : see ``sample_diameters``.

    Returns
    -------
    x : (n, 2) centres [m]; radius : (n,) [m], largest first; info : dict with the
    achieved ``area_fraction`` and the number of ``rejected`` diameters.
    """
    area = polygon_area(poly)
    target = area_fraction * area
    d = sample_diameters(max(2000, int(40 * target / (np.pi * d_min**2 / 4)) // 10 + 2000), d_min, d_max, sieve, rng)
    d = rng.permutation(d)
    cum = np.cumsum(np.pi * d**2 / 4)
    while cum[-1] < target:  # more grains needed
        more = rng.permutation(sample_diameters(len(d), d_min, d_max, sieve, rng))
        d = np.concatenate([d, more])
        cum = np.cumsum(np.pi * d**2 / 4)
    d = np.sort(d[: int(np.searchsorted(cum, target)) + 1])[::-1].copy()
    radius = 0.5 * d
    cs = max(2.0 * radius.min(), np.sqrt(area / len(radius)))
    x0, y0 = float(poly[:, 0].min()), float(poly[:, 1].min())
    nx = int(np.ceil((poly[:, 0].max() - x0) / cs)) + 1
    ny = int(np.ceil((poly[:, 1].max() - y0) / cs)) + 1
    pos = np.zeros((len(radius), 2))
    placed = np.zeros(len(radius), np.uint8)
    if _rsa(poly, radius, x0, y0, cs, nx, ny, int(rng.integers(2**31 - 1)), max_tries, pos, placed) < 0:
        raise RuntimeError("RSA cell buffer overflow")
    keep = placed.astype(bool)
    x, r = pos[keep], radius[keep]
    return (
        x,
        r,
        {"area_fraction": float(np.pi * np.sum(r**2) / area), "rejected": int((~keep).sum()), "n": int(keep.sum())},
    )


@njit(cache=True, nogil=True)
def _sweep_pairs(x, radius, order, factor, extra, out):
    """All pairs with ``d < factor (Ri + Rj) + extra`` by sweep-and-prune on x; returns
    the count (or ``-count`` when ``out`` is too small)."""
    n = x.shape[0]
    m = 0
    cap = out.shape[0]
    for a in range(n):
        i = order[a]
        xi = x[i, 0]
        yi = x[i, 1]
        ri = radius[i]
        hi = xi + factor * ri
        for b in range(a + 1, n):
            j = order[b]
            if x[j, 0] - factor * radius[j] > hi + extra:
                break
            dx = x[j, 0] - xi
            dy = x[j, 1] - yi
            cut = factor * (ri + radius[j]) + extra
            if dx * dx + dy * dy < cut * cut:
                if m < cap:
                    out[m, 0] = min(i, j)
                    out[m, 1] = max(i, j)
                m += 1
    return m if m <= cap else -m


def bond_pairs(x: np.ndarray, radius: np.ndarray, gamma: float, extra: float = 0.0) -> np.ndarray:
    """(m, 2) int32 pairs ``i < j`` with centre distance ``d < gamma (R_i + R_j) + extra``
    [m], sorted by ``i n + j`` (sweep-and-prune on x, exact for any size ratio)."""
    order = np.argsort(x[:, 0] - gamma * radius, kind="stable")
    out = np.empty((max(16, 8 * len(radius)), 2), np.int32)
    m = _sweep_pairs(x, radius, order, gamma, extra, out)
    if m < 0:
        out = np.empty((-m, 2), np.int32)
        m = _sweep_pairs(x, radius, order, gamma, extra, out)
    p = out[:m]
    key = p[:, 0].astype(np.int64) * len(radius) + p[:, 1]
    return p[np.argsort(key, kind="stable")].copy()


def remove_unbonded(x: np.ndarray, radius: np.ndarray, pairs: np.ndarray):
    """Drop discs with no bond; returns ``x, radius, pairs`` renumbered and the count removed."""
    deg = np.bincount(pairs.ravel(), minlength=len(radius))
    keep = deg > 0
    new = -np.ones(len(radius), np.int64)
    new[keep] = np.arange(int(keep.sum()))
    p = new[pairs].astype(np.int32)
    return x[keep].copy(), radius[keep].copy(), p, int((~keep).sum())


def _overlap_stats(x: np.ndarray, radius: np.ndarray) -> tuple[float, float, float, int]:
    """Of the touching disc pairs: the overlap per disc ``sum_c delta_c / (Ri + Rj) / n`` [-]
    (small until the packing jams, then ``~ Z/2`` times the mean overlap), the mean relative
    overlap ``delta / (Ri + Rj)`` [-], the mean coordination [-] and the number of discs with
    fewer than two contacts (rattlers)."""
    p = bond_pairs(x, radius, 1.0)
    if len(p) == 0:
        return 0.0, 0.0, 0.0, len(radius)
    ri, rj = radius[p[:, 0]], radius[p[:, 1]]
    d = np.linalg.norm(x[p[:, 1]] - x[p[:, 0]], axis=1)
    rel = (ri + rj - d) / (ri + rj)
    deg = np.bincount(p.ravel(), minlength=len(radius))
    return float(np.sum(rel) / len(radius)), float(np.mean(rel)), 2.0 * len(p) / len(radius), int((deg < 2).sum())


def compact_in_polygon(
    poly: np.ndarray,
    x: np.ndarray,
    radius: np.ndarray,
    *,
    E: float = 1e9,
    density: float = 2600.0,
    overlap_target: float = 1e-3,
    growth_per_step: float = 2e-5,
    chunk: int = 50,
    relax_steps: int = 2000,
    max_steps: int = 400_000,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Dense packing by radius growth: frictionless discs inside the outline's walls grow by a
    common factor until jammed.

    Every ``chunk`` steps all radii are multiplied by ``1 + growth_per_step chunk`` (masses
    follow, the growth slows down linearly as the overlap per disc approaches its target);
    growth stops when the overlap per disc ``sum_c delta_c / (Ri + Rj) / n`` reaches
    ``overlap_target`` and the assembly relaxes ``relax_steps`` steps; when a quarter of the
    target survives, the packing has jammed (with ``Z ~ 4`` contacts per disc the mean overlap
    is about half the overlap per disc); otherwise the overlap was a dynamic transient and the
    growth resumes four times slower.  The discs move under the specimen kernel
    (:func:`femdem_rve.specimen.kernel.run_specimen_loop`: the same contact law, friction 0,
    no bonds, walls = the polygon's edges, Cundall damping 0.7, dashpot 0.5 of critical);
    ``E`` only sets the overlaps of the compacted state (the bonds later start at the
    compacted distances, stress-free).

    Returns
    -------
    x : (n, 2) [m]; radius : (n,) [m] (grown); info : dict with ``growth`` (final / initial
    radius [-]), ``compaction_steps``, ``overlap_per_disc`` and ``mean_overlap`` [-],
    ``contact_coordination`` [-], ``phases`` (growth phases; each next one 4 times slower),
    ``rattlers`` (discs with < 2 contacts).
    """
    x = np.ascontiguousarray(x, dtype=float).copy()
    r = np.asarray(radius, float).copy()
    n = len(r)
    k = len(poly)
    wseg = np.array([[poly[a, 0], poly[a, 1], poly[(a + 1) % k, 0], poly[(a + 1) % k, 1]] for a in range(k)])
    wvel = np.zeros((k, 2))
    wfs = np.zeros((n, k))
    clamp = -np.ones(n, np.int64)
    v = np.zeros((n, 2))
    omega = np.zeros(n)
    e_i = np.zeros(0, np.int32)
    e_k = np.zeros(0, np.int64)
    e_f = np.zeros(0)
    balive = np.zeros(0, np.uint8)
    cap = 8 * n + 64
    ci = np.zeros(cap, np.int32)
    cj = np.zeros(cap, np.int32)
    cfs = np.zeros(cap)
    cfn = np.zeros(cap)
    cmr = np.zeros(cap)
    counters = np.zeros(SPEC_N_COUNTERS, np.int64)
    x_build = x.copy()
    rec = np.zeros((1, len(REC_COLS)))
    no_bonds = Bonds(e_i, e_i, e_k, e_f, e_f, e_f, e_f, e_f, e_f, balive, e_k, e_f, e_f)
    walls = Walls(wseg, wvel, wfs, clamp, False)
    law = SpecimenLaw(E, 0.2, 0.0, 0.0, 0.5, 0.7, None, None)  # friction 0, dashpot 0.5, Cundall damping 0.7
    r0 = r.copy()
    steps = 0
    growing = True
    relaxed = 0
    ratio = 0.0
    g = growth_per_step
    phases = 0
    while steps < max_steps:
        if growing:
            r *= 1.0 + g * chunk * max(0.05, 1.0 - ratio)
        mass = density * np.pi * r**2
        inertia = 0.5 * mass * r**2
        dt = 0.2 * wall_spring_dt(r, mass, E)
        skin = 0.5 * float(r.min())
        while True:
            got = run_specimen_loop(
                SpecimenDiscs(x, v, omega, r, mass, inertia, x_build),
                no_bonds,
                FrictionalContacts(ci, cj, cfs, cfn, cmr),
                walls,
                law,
                SpecimenRun(dt, skin, chunk, 0, rec, True),
                counters,
            )
            if got >= 0:
                break
            cap = int(counters[SPEC_NEEDED] * 1.5) + 64
            ci = np.zeros(cap, np.int32)
            cj = np.zeros(cap, np.int32)
            cfs = np.zeros(cap)
            cfn = np.zeros(cap)
            cmr = np.zeros(cap)
            counters[SPEC_M] = 0
        steps += chunk
        ratio = _overlap_stats(x, r)[0] / overlap_target
        if growing:
            if ratio >= 1.0:
                growing = False
                relaxed = 0
        else:
            relaxed += chunk
            if relaxed >= relax_steps:
                phases += 1
                if ratio >= 0.25:
                    break  # the overlaps survived relaxation: jammed
                growing = True  # a transient (dynamic) overlap: grow on, four times slower
                g *= 0.25
    od, ov, z, ratt = _overlap_stats(x, r)
    return (
        x,
        r,
        {
            "growth": float(r[0] / r0[0]),
            "compaction_steps": steps,
            "overlap_per_disc": od,
            "mean_overlap": ov,
            "contact_coordination": z,
            "rattlers": ratt,
            "jammed": not growing,
            "phases": phases,
        },
    )
