"""Deterministic elementary functions: the same bits on every IEEE 754 host.

glibc's libm picks its exp / log / sin / cos / pow by the CPU (an FMA variant where the CPU has
FMA) and numpy's float64 exp / log / power / arctan2 / tan have AVX2 / AVX-512 loops of their own,
so ``math.exp(x)`` and ``np.exp(x)`` differ between hosts in the last bit for some ``x``, and a
chaotic DEM turns such a bit into another packing (docs/reproducibility.md).  The functions here
use only ``+ - * /``, ``sqrt`` (all correctly rounded by IEEE 754), ``floor`` and exact scaling by
powers of two (``frexp`` / ``ldexp``), in a fixed order, so they give the same bits under CPython,
under numba (no ``fastmath``: LLVM neither contracts to FMA nor reassociates, checked by
``tests/protocol/test_detmath.py`` on the generated assembly) and on any x86-64 CPU.

Accuracy (measured against ``math`` by ``tests/protocol/test_detmath.py`` on 10^5 points per
function over the ranges femdem uses): ``exp``, ``log``, ``sin``, ``cos`` within 2 units in the
last place (ulp), ``atan2`` within 2 ulp, ``tan`` within 4 ulp, ``pow(x, y) = exp(y log x)``
within ``2 + 2 |y log x|`` ulp.  ``sin`` / ``cos`` / ``tan`` accept ``|x| <= 2^20 pi/2`` (about
1.6e6 rad) and return NaN beyond.

Every function is numba-jitted when numba is importable (``cache=True``) and plain Python
otherwise; the jitted and the plain versions give the same bits (``.py_func`` is the plain one).
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

__all__ = [
    "exp",
    "log",
    "log2",
    "pow",
    "sin",
    "cos",
    "tan",
    "atan",
    "atan2",
    "radians",
    "exp_array",
    "geomspace",
    "sin_cos_array",
    "det2",
    "inv2",
    "mm2",
    "self_check",
]

try:  # numba is a dependency of femdem-rve and femdem-macro, not of the protocol package itself
    from numba import njit as _njit

    def _jit(f):
        return _njit(cache=True, nogil=True)(f)
except ImportError:  # pragma: no cover - exercised only without numba

    def _jit(f):
        return f


_LN2_HI = 6.93147180369123816490e-01  # ln 2 with its 21 low bits zero: k * _LN2_HI is exact for |k| < 2^11
_LN2_LO = 1.90821492927058770002e-10  # ln 2 - _LN2_HI
_INV_LN2 = 1.44269504088896338700e00
_LN2 = 0.6931471805599453
_SQRT_HALF = 0.7071067811865476
# pi/2 in three parts of 33 bits each (fdlibm's pio2_1, pio2_2, pio2_3) and the remainder
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_PIO2_3T = 8.47842766036889956997e-32
_INV_PIO2 = 6.36619772367581382433e-01
_PI_HI = 3.14159265358979311600e00  # nearest double to pi
_PI_LO = 1.22464679914735317720e-16  # pi - _PI_HI
_PIO2_HI = 1.57079632679489655800e00
_PIO2_LO = 6.12323399573676588613e-17
_PIO4_HI = 7.85398163397448278999e-01
_PIO4_LO = 3.06161699786838301793e-17
# atan(0.5), atan(1.5) as hi + lo (fdlibm's atanhi / atanlo)
_ATAN_HALF_HI = 4.63647609000806093515e-01
_ATAN_HALF_LO = 2.26987774529616870924e-17
_ATAN_3HALF_HI = 9.82793723247329054082e-01
_ATAN_3HALF_LO = 1.39033110312309984516e-17
_TRIG_LIMIT = 1647099.3291652855  # 2^20 pi / 2


@_jit
def exp(x):
    """``e^x`` for a float ``x`` (inf above 709.78, 0 below -745.13; NaN stays NaN)."""
    if x != x:
        return x
    if x > 709.782712893384:
        return math.inf
    if x < -745.1332191019412:
        return 0.0
    k = math.floor(x * _INV_LN2 + 0.5)
    r = (x - k * _LN2_HI) - k * _LN2_LO  # |r| <= ln2 / 2 (+ a few ulp)
    # Taylor series of e^r - 1 to r^17 / 17!, Horner; the truncation is below 2^-60 for |r| < 0.35
    p = 1.0 / 355687428096000.0
    p = p * r + 1.0 / 20922789888000.0
    p = p * r + 1.0 / 1307674368000.0
    p = p * r + 1.0 / 87178291200.0
    p = p * r + 1.0 / 6227020800.0
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    em1 = r + (r * r) * p
    ki = int(k)
    if ki < -1020:  # scale in two steps so that the subnormal result is rounded once, near the end
        return math.ldexp(math.ldexp(1.0 + em1, ki + 600), -600)
    return math.ldexp(1.0 + em1, ki)


@_jit
def _log_parts(x):
    """``log(x) = e ln2 + s`` for a finite ``x > 0``: returns ``(e, s)``, ``|s| <= 0.35``."""
    m, e = math.frexp(x)  # x = m 2^e, m in [0.5, 1)
    if m < _SQRT_HALF:
        m *= 2.0
        e -= 1
    f = (m - 1.0) / (m + 1.0)  # m - 1 is exact (Sterbenz); |f| <= 0.1716
    z = f * f
    # atanh series: log m = 2 f (1 + z/3 + z^2/5 + ...), to z^13 (truncation < 2^-62)
    p = 1.0 / 27.0
    p = p * z + 1.0 / 25.0
    p = p * z + 1.0 / 23.0
    p = p * z + 1.0 / 21.0
    p = p * z + 1.0 / 19.0
    p = p * z + 1.0 / 17.0
    p = p * z + 1.0 / 15.0
    p = p * z + 1.0 / 13.0
    p = p * z + 1.0 / 11.0
    p = p * z + 1.0 / 9.0
    p = p * z + 1.0 / 7.0
    p = p * z + 1.0 / 5.0
    p = p * z + 1.0 / 3.0
    s = 2.0 * f + (2.0 * f) * (z * p)
    return e, s


@_jit
def _log_edge(x):
    """``(True, value)`` where a logarithm of ``x`` has a fixed value (NaN below 0 and for NaN,
    ``-inf`` at 0, ``inf`` at ``inf``), ``(False, 0.0)`` elsewhere."""
    if x != x or x < 0.0:
        return True, math.nan
    if x == 0.0:
        return True, -math.inf
    if x == math.inf:
        return True, x
    return False, 0.0


@_jit
def log(x):
    """Natural logarithm of a float ``x`` (``-inf`` at 0, NaN below 0, ``inf`` at ``inf``)."""
    edge, v = _log_edge(x)
    if edge:
        return v
    e, s = _log_parts(x)
    return (e * _LN2_HI) + (s + e * _LN2_LO)


@_jit
def log2(x):
    """Base-2 logarithm (exact for powers of two)."""
    edge, v = _log_edge(x)
    if edge:
        return v
    e, s = _log_parts(x)
    return e + s * _INV_LN2


@_jit
def pow(x, y):
    """``x^y`` for ``x > 0`` as ``exp(y log x)`` (``x == 0``: 0 for ``y > 0``; ``x < 0``: NaN unless ``y``
    is 0).  ``y`` equal to 0, 1, 2 or 0.5 gives 1, x, x*x, sqrt(x) exactly."""
    if y == 0.0:
        return 1.0
    if y == 1.0:
        return x
    if y == 2.0:
        return x * x
    if y == 0.5 and x >= 0.0:
        return math.sqrt(x)
    if x == 0.0:
        return 0.0 if y > 0.0 else math.inf
    if x < 0.0 or x != x or y != y:
        return math.nan
    return exp(y * log(x))


@_jit
def _reduce_pio2(x):
    """``x = n pi/2 + r`` for ``|x| <= 2^20 pi/2``: returns ``(n mod 4, r)``, ``|r| <= pi/4`` (+ ulp)."""
    n = math.floor(x * _INV_PIO2 + 0.5)
    r = x - n * _PIO2_1  # exact: n has <= 21 bits, _PIO2_1 33
    w = n * _PIO2_2  # exact as well
    t = r
    r = t - w
    w = n * _PIO2_3 - ((t - r) - w)
    r = r - w
    r = r - n * _PIO2_3T
    q = int(n) % 4
    if q < 0:
        q += 4
    return q, r


@_jit
def _sin_kernel(r):
    z = r * r
    p = 1.0 / 355687428096000.0  # 1/17!
    p = p * z - 1.0 / 1307674368000.0
    p = p * z + 1.0 / 6227020800.0
    p = p * z - 1.0 / 39916800.0
    p = p * z + 1.0 / 362880.0
    p = p * z - 1.0 / 5040.0
    p = p * z + 1.0 / 120.0
    p = p * z - 1.0 / 6.0
    return r + r * (z * p)


@_jit
def _cos_kernel(r):
    z = r * r
    p = -1.0 / 6402373705728000.0  # -1/18!
    p = p * z + 1.0 / 20922789888000.0
    p = p * z - 1.0 / 87178291200.0
    p = p * z + 1.0 / 479001600.0
    p = p * z - 1.0 / 3628800.0
    p = p * z + 1.0 / 40320.0
    p = p * z - 1.0 / 720.0
    p = p * z + 1.0 / 24.0
    hz = 0.5 * z
    w = 1.0 - hz
    # 1 - z/2 + z^2 p, with the rounding error of 1 - z/2 added back (fdlibm's trick)
    return w + (((1.0 - w) - hz) + (z * z) * p)


@_jit
def _sin_quadrant(q, r):
    """``sin(q pi/2 + r)`` for a quadrant ``q`` in 0..3 and ``|r| <= pi/4``."""
    if q == 0:
        return _sin_kernel(r)
    if q == 1:
        return _cos_kernel(r)
    if q == 2:
        return -_sin_kernel(r)
    return -_cos_kernel(r)


@_jit
def sin(x):
    """Sine of ``x`` [rad], ``|x| <= 2^20 pi/2`` (NaN beyond)."""
    if not abs(x) <= _TRIG_LIMIT:
        return math.nan
    q, r = _reduce_pio2(x)
    return _sin_quadrant(q, r)


@_jit
def cos(x):
    """Cosine of ``x`` [rad], ``|x| <= 2^20 pi/2`` (NaN beyond)."""
    if not abs(x) <= _TRIG_LIMIT:
        return math.nan
    q, r = _reduce_pio2(x)
    return _sin_quadrant((q + 1) % 4, r)  # cos x = sin(x + pi/2): one quadrant on


@_jit
def tan(x):
    """Tangent of ``x`` [rad] as sin / cos of one reduction, ``|x| <= 2^20 pi/2`` (NaN beyond)."""
    if not abs(x) <= _TRIG_LIMIT:
        return math.nan
    q, r = _reduce_pio2(x)
    s = _sin_kernel(r)
    c = _cos_kernel(r)
    if q == 0 or q == 2:
        return s / c
    return -c / s


@_jit
def _atan_series(t):
    """``atan(t)`` for ``|t| <= 7/16``: Taylor series to ``t^47`` (truncation < 2^-57)."""
    z = t * t
    p = 0.0
    for k in range(23, 0, -1):
        c = 1.0 / (2 * k + 1)
        p = p * z + (c if k % 2 == 0 else -c)
    return t + t * (z * p)


@_jit
def atan(x):
    """Arctangent of ``x`` [rad], in ``[-pi/2, pi/2]`` (fdlibm's argument reduction)."""
    if x != x:
        return x
    t = abs(x)
    if t < 0.4375:
        r = _atan_series(t)
    elif t < 0.6875:  # atan(1/2) + atan((2t - 1) / (2 + t))
        r = _ATAN_HALF_HI + (_atan_series((2.0 * t - 1.0) / (2.0 + t)) + _ATAN_HALF_LO)
    elif t < 1.1875:  # pi/4 + atan((t - 1) / (t + 1))
        r = _PIO4_HI + (_atan_series((t - 1.0) / (t + 1.0)) + _PIO4_LO)
    elif t < 2.4375:  # atan(3/2) + atan((t - 1.5) / (1 + 1.5 t))
        r = _ATAN_3HALF_HI + (_atan_series((t - 1.5) / (1.0 + 1.5 * t)) + _ATAN_3HALF_LO)
    elif t < 1e17:  # pi/2 - atan(1/t)
        r = _PIO2_HI + (_PIO2_LO - _atan_series(1.0 / t))
    else:
        r = _PIO2_HI
    return r if x >= 0.0 else -r


@_jit
def atan2(y, x):
    """Angle [rad] of the point ``(x, y)``, in ``[-pi, pi]`` (``atan2(0, 0) = 0``, signs as C's atan2
    for finite arguments)."""
    if x != x or y != y:
        return math.nan
    if y == 0.0:
        if x > 0.0 or (x == 0.0 and math.copysign(1.0, x) > 0.0):
            return y
        return math.copysign(_PI_HI, y)
    if x == 0.0:
        return math.copysign(_PIO2_HI, y)
    ay, ax = abs(y), abs(x)
    if ay <= ax:
        a = atan(ay / ax)
    else:
        a = _PIO2_HI + (_PIO2_LO - atan(ax / ay))
    if x < 0.0:
        a = _PI_HI + (_PI_LO - a)
    return a if y > 0.0 else -a


@_jit
def radians(deg):
    """Degrees to radians, ``deg * (pi / 180)`` (one correctly rounded product, as ``math.radians``)."""
    return deg * (math.pi / 180.0)


@_jit
def exp_array(x):
    """:func:`exp` of every entry of a float64 array (any shape), a new array."""
    flat = x.ravel()
    out = np.empty(flat.shape[0])
    for i in range(flat.shape[0]):
        out[i] = exp(flat[i])
    return out.reshape(x.shape)


@_jit
def sin_cos_array(x):
    """``(sin(x), cos(x))`` of every entry of a float64 array (any shape), two new arrays."""
    flat = x.ravel()
    s = np.empty(flat.shape[0])
    c = np.empty(flat.shape[0])
    for i in range(flat.shape[0]):
        s[i] = sin(flat[i])
        c[i] = cos(flat[i])
    return s.reshape(x.shape), c.reshape(x.shape)


def geomspace(start: float, stop: float, n: int) -> np.ndarray:
    """``n`` points from ``start`` to ``stop`` (both > 0, endpoints exact) in geometric progression,
    ``start exp(k / (n - 1) log(stop / start))``: numpy's ``geomspace`` without its SIMD power loop."""
    start, stop = float(start), float(stop)
    if not (start > 0.0 and stop > 0.0):
        raise ValueError("geomspace: start and stop must be > 0")
    if n < 2:
        return np.full(max(n, 0), start)
    t = np.arange(n, dtype=np.float64) / float(n - 1)
    out = start * exp_array(t * log(stop / start))
    out[0], out[-1] = start, stop
    return out


def self_check() -> str:
    """Hash [hex, 16 digits] of every function here on a fixed grid of 2000 arguments: the same on every
    host if this module is bitwise reproducible there (recorded in each run manifest)."""
    h = hashlib.sha256()
    for i in range(2000):
        v = 0.001 + 0.0173 * i
        for y in (
            exp(v - 17.0),
            log(v),
            log2(v),
            pow(v, 0.37),
            sin(v),
            cos(v),
            tan(v - 17.0),
            atan(v - 17.0),
            atan2(v - 17.0, 3.1 - 0.003 * i),
        ):
            h.update(float.hex(float(y)).encode())
    return h.hexdigest()[:16]


def det2(a: np.ndarray) -> np.ndarray:
    """Determinant of 2x2 matrices ``a`` (..., 2, 2), ``a00 a11 - a01 a10`` (no LAPACK: its result
    depends on which OpenBLAS kernel the CPU selects)."""
    a = np.asarray(a, dtype=np.float64)
    return a[..., 0, 0] * a[..., 1, 1] - a[..., 0, 1] * a[..., 1, 0]


def inv2(a: np.ndarray) -> np.ndarray:
    """Inverse of 2x2 matrices ``a`` (..., 2, 2) by the adjugate over the determinant (no LAPACK)."""
    a = np.asarray(a, dtype=np.float64)
    d = det2(a)
    out = np.empty(a.shape)
    out[..., 0, 0] = a[..., 1, 1] / d
    out[..., 0, 1] = -a[..., 0, 1] / d
    out[..., 1, 0] = -a[..., 1, 0] / d
    out[..., 1, 1] = a[..., 0, 0] / d
    return out


def mm2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Product of 2x2 matrices ``a @ b`` (broadcast over leading axes) from elementwise products and one
    addition per entry, in a fixed order (numpy's ``@`` calls BLAS, whose kernels differ per CPU)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return a[..., :, 0:1] * b[..., 0:1, :] + a[..., :, 1:2] * b[..., 1:2, :]
