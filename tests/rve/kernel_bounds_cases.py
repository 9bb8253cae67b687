"""Adversarial inputs for the DEM kernels (run by ``test_kernel_bounds.py`` in a subprocess with
``NUMBA_BOUNDSCHECK=1``): every case must end in a result or a clear Python exception, never in an
out-of-bounds index (``IndexError`` under the bounds check, heap corruption without it).

Prints one JSON object: ``{case: {"outcome": "ok" | exception class name, "message": ...}}``.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from femdem_rve.engine import run_steps, time_step
from femdem_rve.job import run_increment
from femdem_rve.neighbours import (REBUILD_NONFINITE, REBUILD_THIN_CELL, REBUILD_TOO_MANY, brute_force_keys,
                                   rebuild)
from femdem_rve.packing import build_contacts, make_state
from femdem_rve.params import DemParams


def _params(**kw) -> DemParams:
    base = dict(E=1e8, friction_deg=30.0, viscous=True, viscous_zeta=0.5, fixed_steps=50, strain_per_step=1e-3)
    base.update(kw)
    return DemParams(**base)


def _lattice(n_side: int, r: float, gap: float = 0.02, jitter: float = 0.0, seed: int = 1):
    """Discs of radius ~``r`` on an n_side x n_side square lattice (spacing 2 r (1 + gap))."""
    rng = np.random.default_rng(seed)
    a = 2.0 * r * (1.0 + gap)
    side = n_side * a
    g = (np.arange(n_side) + 0.5) / n_side
    s = np.array([[x, y] for x in g for y in g])
    radius = r * (1.0 + jitter * rng.uniform(-1, 1, len(s)))
    return s, radius, np.eye(2) * side


def _state(params, n_side=8, r=1e-3, **kw):
    s, radius, h = _lattice(n_side, r, **kw)
    return make_state(radius, s, h, params)


def _rebuild_code(st, s=None, h=None, cap=None) -> int:
    s = (st.s if s is None else s).copy()
    h = st.h if h is None else h
    cap = cap or (64 * st.n + 4096 + st.m)
    pi = np.zeros(cap, np.int32); pi[:st.m] = st.pi
    pj = np.zeros(cap, np.int32); pj[:st.m] = st.pj
    img = np.zeros((cap, 2), np.int32); img[:st.m] = st.img
    fs = np.zeros(cap); fn = np.zeros(cap)
    return int(rebuild(s, np.ascontiguousarray(h), st.radius, st.r_cut, st.skin, pi, pj, img, st.m, fs, fn,
                       None, None, np.empty_like(s)))


def case_huge_stretch():
    """The cell stretched 10^6 times in x over one loading path: the discs separate, no contact."""
    p = _params()
    st = _state(p)
    h_path = np.array([st.h @ np.diag([1.0 + 1e6 * t, 1.0]) for t in np.linspace(0, 1, 40)[1:]])
    code = _rebuild_code(st, h=st.h @ np.diag([1e6, 1.0]))
    assert code >= 0, code  # a count: the few pairs along y
    out = run_steps(st, p, n_total=60, h_path=h_path)
    assert np.isfinite(st.s).all() and out["n_active"] == 0, out
    return f"rebuild of the stretched cell: {code} candidates; {out['steps']} steps, {out['n_active']} contacts"


def case_compression_to_overlap():
    """The cell squeezed below one disc diameter: rebuild signals a thin cell, run_steps raises."""
    p = _params()
    st = _state(p)
    code = _rebuild_code(st, h=st.h * 0.05)
    assert code == REBUILD_THIN_CELL, code
    h_path = np.array([st.h * (1.0 - 0.97 * t) for t in np.linspace(0, 1, 200)[1:]])
    run_steps(st, p, n_total=250, h_path=h_path)  # DemStateError expected
    return "no error"


def case_many_grains_in_one_spot():
    """Every disc at the same point of a large cell: n (n - 1) / 2 candidates, over the cap for 400."""
    p = _params()
    st = _state(p, n_side=20)
    s_same = np.full_like(st.s, 0.5)
    code = _rebuild_code(st, s=s_same)
    assert code == REBUILD_TOO_MANY, code
    small = _state(p, n_side=6)  # 36 discs piled up: 630 candidates, under the cap: a result
    small_code = _rebuild_code(small, s=np.full_like(small.s, 0.5))
    assert small_code == 36 * 35 // 2, small_code
    st.s[:] = s_same
    run_steps(st, p, n_total=5)  # DemStateError expected (the first rebuild of the pile)
    return "no error"


def case_nonfinite_positions():
    """A NaN position (what an unstable run leaves) is a signal, not an index."""
    p = _params()
    st = _state(p)
    s = st.s.copy()
    s[3, 0] = np.nan
    assert _rebuild_code(st, s=s) == REBUILD_NONFINITE
    s[3, 0] = np.inf
    assert _rebuild_code(st, s=s) == REBUILD_NONFINITE
    return "signalled"


def case_runaway_velocity():
    """The failure mode of issue 20: an unstable run ends with inf/NaN velocities and positions; the
    next Verlet rebuild binned the NaN positions into a negative cell index and wrote out of bounds
    (heap corruption: munmap_chunk(), exit 134). Now the rebuild signals it, run_steps raises."""
    p = _params()
    st = _state(p, gap=-0.02)
    build_contacts(st)
    st.u[5] = [np.inf, 1.0]
    run_steps(st, p, n_total=50)  # DemStateError expected
    return "no error"


def case_unstable_time_step():
    """A time step 200 times the stable one on overlapping undamped discs: whatever the velocities
    do, the run ends in a result or a DemStateError."""
    p = _params(viscous=False, friction_deg=0.0)
    st = _state(p, gap=-0.05, jitter=0.2)  # overlapping discs: stored elastic energy
    build_contacts(st)
    dt = 200.0 * time_step(st, p)
    out = run_steps(st, p, n_total=3000, dt=dt)
    return f"{out['steps']} steps, max |u| = {np.abs(st.u).max():.3g} m/s"


def case_servo_crush():
    """A servo that compresses the cell without limit: the kernel stops with a signal."""
    p = _params()
    st = _state(p, gap=0.5)
    servo = dict(l_presc=np.diag([-200.0, -200.0]), mask=np.zeros((2, 2)), target=np.zeros((2, 2)), scale=1.0,
                 rate_max=0.0, tol=0.0)
    run_steps(st, p, n_total=200000, servo=servo)
    return "no error"


def case_graded_big_discs_thin_cell():
    """A 32:1 graded packing (big discs searched over images) in a cell just above the largest disc,
    and the brute-force reference on a cell thinner than that (image range refused, no endless loop)."""
    p = _params()
    rng = np.random.default_rng(3)
    radius = np.concatenate([np.full(60, 2.5e-4), [4e-3, 4e-3]])
    s = rng.uniform(0, 1, (62, 2))
    st = make_state(radius, s, np.eye(2) * 8.2e-3, p)
    out = run_steps(st, p, n_total=20)
    try:
        brute_force_keys(st.s, st.h * 1e-3, st.radius, st.skin)
    except ValueError:
        return f"{out['steps']} steps; brute force refused"
    raise AssertionError("brute_force_keys accepted a cell 1000 times thinner than its discs")


def case_increment_refusals():
    """The RVE refuses an increment that inverts or degenerates its cell, or is not finite."""
    p = _params()
    st = _state(p)
    msgs = []
    for dF in (np.diag([-1.2, 0.0]), np.diag([-0.9, 0.0]), np.array([[np.nan, 0.0], [0.0, 0.0]])):
        try:
            run_increment(st, dF, p)
        except ValueError as exc:
            msgs.append(str(exc))
            continue
        raise AssertionError(f"dF {dF.tolist()} accepted")
    assert "invert" in msgs[0] and "largest disc" in msgs[1] and "finite" in msgs[2], msgs
    return " | ".join(msgs)


def case_issue20_replay():
    """The run_steps call of issue 20 that raised IndexError at dab8f75 (demo scene, 60 grains, top
    displaced by +0.5 in one increment): a Newton iterate F = [[0.058, 0.24], [0.056, 2.70]] (det 0.14)
    squeezes the cell to 1.5 mm, a fifth of its largest disc. Replayed on the kernel it stops with a
    thin-cell DemStateError; the RVE refuses the increment before any step."""
    import dataclasses
    import json
    from pathlib import Path

    from femdem_rve.cell import polar_path
    from femdem_rve.snapshot import decode

    data = Path(__file__).with_name("data")
    meta = json.loads((data / "issue20-thin-cell.json").read_text())
    st = decode((data / "issue20-thin-cell.snapshot").read_bytes())
    fields = {f.name for f in dataclasses.fields(DemParams)}
    p = DemParams(**{k: v for k, v in meta["params"].items() if k in fields})
    F_new = np.array(meta["F_new"])
    try:
        run_increment(st, F_new - st.F, p)
    except ValueError as exc:
        assert "degenerate cell" in str(exc), exc
    else:
        raise AssertionError("the RVE accepted the increment of issue 20")
    h_path = polar_path(st.F, F_new, st.h0, meta["n_load"])
    run_steps(st, p, n_total=meta["n_total"], h_path=h_path, dt=meta["dt"])  # DemStateError expected
    return "no error"


CASES = {name[5:]: fn for name, fn in sorted(globals().items()) if name.startswith("case_")}


def main(names: list[str]) -> int:
    report = {}
    for name in names or list(CASES):
        try:
            report[name] = {"outcome": "ok", "message": CASES[name]()}
        except Exception as exc:  # reported, judged by the test
            report[name] = {"outcome": type(exc).__name__, "message": str(exc)[:400]}
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
