"""O(N) neighbour search against brute force; contacts across periodic (sheared) faces."""
import numpy as np
import pytest

from femdem_rve.neighbours import brute_force_keys, candidate_keys, choose_r_cut, decode_keys
from femdem_rve.packing import make_state
from femdem_rve.params import DemParams
from femdem_rve.sieve import sample_diameters


def _cell(side, shear, angle):
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return rot @ np.array([[side, shear * side], [0.0, side * 0.9]])


@pytest.mark.parametrize("shear,angle,seed", [(0.0, 0.0, 1), (0.3, 0.0, 2), (-0.7, 0.4, 3),
                                              (1.5, 1.0, 4), (0.45, -2.0, 5)])
@pytest.mark.parametrize("ratio", [1.0, 4.0, 32.0])
def test_grid_equals_brute_force(shear, angle, seed, ratio):
    rng = np.random.default_rng(seed)
    n = 300
    d = sample_diameters(n, 0.5e-3, 0.5e-3 * ratio, None, rng)
    r = 0.5 * d
    side = np.sqrt(np.sum(np.pi * r ** 2) / 0.6)
    side = max(side, 2.5 * d.max())
    h = _cell(side, shear, angle)
    s = rng.random((n, 2))
    skin = 0.4 * r.min()
    got = candidate_keys(s, h, r, choose_r_cut(r), skin)
    ref = brute_force_keys(s, h, r, skin)
    assert got.shape[0] > n // 4
    np.testing.assert_array_equal(got, ref)


def _pair_state(s, h, r=(1e-3, 1e-3)):
    p = DemParams(kn=1e6)
    return make_state(np.asarray(r), np.asarray(s, float), h, p), p


@pytest.mark.parametrize("s,img", [
    ([[0.005, 0.5], [0.995, 0.5]], (-1, 0)),          # across x face
    ([[0.5, 0.005], [0.5, 0.995]], (0, -1)),          # across y face
    ([[0.005, 0.005], [0.995, 0.995]], (-1, -1)),     # across the corner
])
def test_contact_across_each_periodic_face(s, img):
    h = np.eye(2) * 0.1    # 0.01 reduced = 1 mm: centres 1.0 mm apart, radii 1 mm -> overlap
    st, p = _pair_state(s, h)
    assert st.m == 1
    assert tuple(st.img[0]) == img
    from femdem_rve.engine import run_steps
    run_steps(st, p, n_total=1)
    assert st.fn[0] > 0.0
    l = h @ (st.s[1] + st.img[0] - st.s[0])
    assert np.linalg.norm(l) == pytest.approx(1e-3 * np.sqrt(np.count_nonzero(img)), rel=1e-6)


def test_contact_across_sheared_face_only():
    # sheared cell: the image of disc 1 shifted by the top face is shifted by gamma*side in x
    side, gamma = 0.1, 0.35
    h = np.array([[side, gamma * side], [0.0, side]])
    # disc 0 near the top face, disc 1 near the bottom face, x offset so that only the
    # sheared image touches: x1_image = x1 + gamma*side
    x0 = np.array([0.5 * side, 0.9995 * side])
    x1_img = x0 + np.array([0.0, 1.9e-3])
    x1 = x1_img - h[:, 1]
    s = np.linalg.solve(h, np.column_stack([x0, x1])).T
    s %= 1.0
    st, _ = _pair_state(s, h)
    keys = brute_force_keys(st.s, h, st.radius, st.skin)
    assert st.m == 1 and keys.shape[0] == 1
    pi, pj, img = decode_keys(keys, 2)
    l = h @ (st.s[pj[0]] + img[0] - st.s[pi[0]])
    assert np.linalg.norm(l) == pytest.approx(1.9e-3, rel=1e-9)
    # the unsheared image would be gamma*side = 35 mm away
    assert abs(img[0][1]) == 1


def test_buffer_overflow_regrows_and_gives_identical_result(packed, params_elastic):
    import dataclasses

    from femdem_rve.cell import polar_path
    from femdem_rve.engine import run_steps
    from femdem_rve.snapshot import encode
    p = dataclasses.replace(params_elastic)
    # compress by 3 %: the candidate list grows past a capacity of exactly m
    F = packed.F
    path = polar_path(F, F @ np.diag([0.97, 0.97]), packed.h0, 1500)
    a, b = packed.copy(), packed.copy()
    oa = run_steps(a, p, n_total=2000, h_path=path)
    ob = run_steps(b, p, n_total=2000, h_path=path, capacity=packed.m)
    assert oa["regrowths"] == 0 and ob["regrowths"] >= 1
    assert b.m > packed.m
    assert encode(a) == encode(b)


def test_history_survives_rebuild_and_wrap():
    # a bonded (unbreakable), sheared pair drifts across the x face: its tangential force must be
    # carried through every Verlet rebuild and the wrap of s into [0, 1).  Reference: the
    # same run with a skin larger than the drift (no rebuild, no wrap, many images).
    from femdem_rve.engine import run_steps

    def run(skin_factor):
        p = DemParams(kn=1e6, ks_kn=0.5, friction_deg=80.0, viscous=False, dt=9e-6,
                      skin_factor=skin_factor, bonds=True, cohesion_Pa=1e12, tensile_Pa=1e12)
        side = 0.05
        s = np.array([[0.99, 0.5], [0.99 + 1.9e-3 / side, 0.5]]) % 1.0
        st = make_state(np.array([1e-3, 1e-3]), s, np.eye(2) * side, p)
        st.bonded[:] = 0
        dist = np.linalg.norm((st.s[st.pj] + st.img - st.s[st.pi]) @ st.h.T, axis=1)
        st.bonded[np.argmin(dist)] = 1                # the touching image
        st.u[:] = [[0.5, 0.002], [0.5, -0.002]]      # common drift + slow tangential shear
        out = run_steps(st, p, n_total=4000)
        active = np.flatnonzero(st.fn != 0.0)
        assert active.size == 1
        return st, out, active[0]

    a, oa, ca = run(0.3)
    b, ob, cb = run(200.0)
    assert oa["rebuilds"] >= 3 and ob["rebuilds"] == 0
    assert np.all(a.s >= 0.0) and np.all(a.s < 1.0) and np.any(b.s > 1.0)   # a wrapped, b not
    assert abs(b.fs[cb]) > 1e-4 * b.fn[cb]        # a real tangential history (discs roll)
    assert a.fs[ca] == pytest.approx(b.fs[cb], rel=1e-9)
    assert a.fn[ca] == pytest.approx(b.fn[cb], rel=1e-9)
