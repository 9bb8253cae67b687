"""femdem_protocol.detmath: accuracy against the C library, jitted == plain Python bit for bit, special
values, and no FMA in its machine code (the property that makes it host-independent)."""
import math
import re

import numpy as np
import pytest

from femdem_protocol import detmath as dm

N = 20_000   # points per range (the module docstring's figures are from 10^5 per function)


def _ulps(a: float, b: float) -> float:
    if a == b:
        return 0.0
    return abs(a - b) / math.ulp(b)


def _worst(f, ref, args) -> float:
    return max(_ulps(f(*x), ref(*x)) for x in args)


rng = np.random.default_rng(12345)
one = lambda lo, hi: [(float(v),) for v in rng.uniform(lo, hi, N)]  # noqa: E731
CASES = {
    # name: (function, reference, arguments, tolerance in ulp)
    "exp": (dm.exp, math.exp, one(-740.0, 709.0) + one(-1.0, 1.0), 2),
    "log": (dm.log, math.log, [(float(v),) for v in np.exp(rng.uniform(-700, 700, N))] + one(0.5, 2.0), 2),
    "log2": (dm.log2, math.log2, [(float(v),) for v in np.exp(rng.uniform(-700, 700, N))] + one(0.5, 2.0), 4),
    "sin": (dm.sin, math.sin, one(-7.0, 7.0) + one(-1e5, 1e5), 2),
    "cos": (dm.cos, math.cos, one(-7.0, 7.0) + one(-1e5, 1e5), 2),
    "tan": (dm.tan, math.tan, one(-1.5, 1.5), 4),
    "atan": (dm.atan, math.atan, one(-5.0, 5.0) + [(float(v),) for v in np.exp(rng.uniform(-30, 30, N))], 2),
    "atan2": (dm.atan2, math.atan2, [(float(a), float(b)) for a, b in rng.standard_normal((N, 2))], 2),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_within_a_few_ulp_of_libm(name):
    f, ref, args, tol = CASES[name]
    assert _worst(f, ref, args) <= tol


def test_pow_within_its_stated_bound_and_exact_special_exponents():
    xs = rng.uniform(1e-4, 10.0, N)
    ys = rng.uniform(-3.0, 3.0, N)
    for x, y in zip(xs, ys):
        x, y = float(x), float(y)
        assert _ulps(dm.pow(x, y), math.pow(x, y)) <= 2 + 2 * abs(y * math.log(x))
    for x in (1e-3, 0.37, 2.0, 5e4):
        assert dm.pow(x, 0.5) == math.sqrt(x) and dm.pow(x, 2.0) == x * x and dm.pow(x, 1.0) == x
        assert dm.pow(x, 0.0) == 1.0


def test_special_values():
    assert dm.exp(0.0) == 1.0 and dm.exp(800.0) == math.inf and dm.exp(-800.0) == 0.0
    assert math.isnan(dm.exp(math.nan))
    assert dm.log(1.0) == 0.0 and dm.log(0.0) == -math.inf and math.isnan(dm.log(-1.0))
    assert all(dm.log2(2.0 ** k) == k for k in range(-1074, 1024, 7))
    assert dm.sin(0.0) == 0.0 and dm.cos(0.0) == 1.0 and dm.atan(0.0) == 0.0
    assert math.isnan(dm.sin(1e7)) and math.isnan(dm.cos(-1e7))    # outside |x| <= 2^20 pi/2
    assert dm.atan2(0.0, 1.0) == 0.0 and dm.atan2(0.0, -1.0) == math.pi and dm.atan2(-0.0, -1.0) == -math.pi
    assert dm.atan2(1.0, 0.0) == math.pi / 2 and dm.atan2(-1.0, 0.0) == -math.pi / 2
    assert dm.atan2(1.0, 1.0) == math.pi / 4 and dm.radians(180.0) == math.pi
    assert dm.tan(dm.radians(45.0)) == pytest.approx(1.0, abs=2e-16)
    assert 1 + 1e-300 > dm.exp(-744.0) > 0.0                      # subnormal result


def test_jitted_and_plain_python_give_the_same_bits():
    xs = rng.uniform(-20.0, 20.0, 3000)
    for f in (dm.exp, dm.sin, dm.cos, dm.tan, dm.atan):
        assert all(float.hex(f(float(x))) == float.hex(f.py_func(float(x))) for x in xs)
    for x in np.abs(xs) + 1e-3:
        assert dm.log(float(x)) == dm.log.py_func(float(x)) and dm.pow(float(x), 0.37) == dm.pow.py_func(float(x), 0.37)
    for a, b in rng.standard_normal((3000, 2)):
        assert dm.atan2(float(a), float(b)) == dm.atan2.py_func(float(a), float(b))
    s, c = dm.sin_cos_array(xs)
    assert s.tobytes() == np.array([dm.sin.py_func(float(x)) for x in xs]).tobytes()
    assert c.tobytes() == np.array([dm.cos.py_func(float(x)) for x in xs]).tobytes()


def test_geomspace_and_the_2x2_algebra():
    g = dm.geomspace(0.5e-3, 16e-3, 4097)
    assert g[0] == 0.5e-3 and g[-1] == 16e-3 and np.all(np.diff(g) > 0)
    assert np.allclose(g, np.geomspace(0.5e-3, 16e-3, 4097), rtol=8 * 2.2e-16, atol=0)   # 8 ulp: both round t log(r)
    with pytest.raises(ValueError, match="start and stop"):
        dm.geomspace(0.0, 1.0, 5)
    a = rng.standard_normal((50, 2, 2))
    b = rng.standard_normal((50, 2, 2))
    assert np.allclose(dm.mm2(a, b), a @ b, rtol=0, atol=1e-15)
    assert np.allclose(dm.det2(a), np.linalg.det(a), rtol=1e-13, atol=1e-15)
    assert np.allclose(dm.mm2(dm.inv2(a), a), np.eye(2), atol=1e-12)


def test_no_fma_in_the_machine_code():
    """numba without fastmath neither contracts a*b+c into an FMA nor reassociates: compiled afresh for
    this CPU (which has FMA), the functions' assembly holds no vfmadd / vfmsub / vfnmadd."""
    from numba import njit

    fresh = {name: njit(nogil=True)(getattr(dm, name).py_func) for name in ("exp", "log", "sin", "atan2", "tan")}
    fresh["exp"](0.3), fresh["log"](0.3), fresh["sin"](0.3), fresh["atan2"](0.3, 0.4), fresh["tan"](0.3)
    fma = re.compile(r"\bv?f(n)?m(add|sub)[0-9a-z]*\b", re.I)
    for name, f in fresh.items():
        asm = f.inspect_asm(f.signatures[0])
        assert re.search(r"\bv?(mul|add|sub)sd\b", asm), name        # it is the floating-point code
        assert not fma.findall(asm), name
