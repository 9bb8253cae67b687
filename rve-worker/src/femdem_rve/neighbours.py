"""O(N) Verlet-list neighbour search in reduced coordinates of a (sheared) periodic cell.

Scheme
------
Discs with ``R <= r_cut`` ("small") are binned into a grid of ``n0 x n1`` slabs in
reduced coordinates; the slab width ``H_a / n_a`` (``H_a`` cell height, see
:func:`femdem_rve.cell.cell_heights`) is at least ``w = 2 r_cut + skin``, so a sheared
cell is handled exactly.  A small disc looks at the 3x3 neighbouring slabs.  A big disc
(``R > r_cut``, few of them under a graded sieve curve) queries the slabs within reach
``ceil((R + r_cut + skin) / (H_a / n_a))``, and big-big pairs are found by brute force
over images.  The grid is therefore sized by the small discs and a 32:1 size ratio
does not make the cells huge.

A pair ``(i, j, k)`` (``i < j``, integer image ``k``) is a candidate when
``|h (s_j + k - s_i)| < R_i + R_j + skin``.  Candidates are sorted by the int64 key
``((i n + j) 64 + k0 + 32) 64 + k1 + 32`` so the contact order (and every force sum)
is deterministic.  History (tangential force, normal force, bond flag, rolling moment)
is carried over by key; bonded pairs are kept even beyond the cutoff.

Buffers have a fixed capacity; :func:`rebuild` returns the needed size without
touching them when they are too small (overflow is a signal, not a crash).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .cell import cell_heights

__all__ = ["candidate_keys", "brute_force_keys", "rebuild", "decode_keys", "choose_r_cut"]

_KB = 64
_KO = 32


def choose_r_cut(radius: np.ndarray) -> float:
    """Grid radius: the largest radius if ``R_max/R_min <= 4``, else ``2 x`` the median
    radius capped so that at most 5 % of discs are treated as big."""
    r = np.sort(radius)
    if r[-1] <= 4.0 * r[0]:
        return float(r[-1])
    q = float(r[int(0.95 * (len(r) - 1))])
    return float(max(min(2.0 * np.median(r), r[-1]), q))


@njit(cache=True, nogil=True, error_model="numpy")
def _key(i, j, k0, k1, n):
    return ((np.int64(i) * n + j) * _KB + (k0 + _KO)) * _KB + (k1 + _KO)


@njit(cache=True, nogil=True, error_model="numpy")
def decode_keys(keys, n):
    """Split keys (m,) int64 into ``pi, pj`` (m,) int32 and ``img`` (m, 2) int32."""
    m = keys.shape[0]
    pi = np.empty(m, np.int32)
    pj = np.empty(m, np.int32)
    img = np.empty((m, 2), np.int32)
    for c in range(m):
        k = keys[c]
        k1 = k % _KB
        k //= _KB
        k0 = k % _KB
        k //= _KB
        pj[c] = k % n
        pi[c] = k // n
        img[c, 0] = k0 - _KO
        img[c, 1] = k1 - _KO
    return pi, pj, img


@njit(cache=True, nogil=True, error_model="numpy")
def _push(buf, cnt, val):
    if cnt >= buf.shape[0]:
        nb = np.empty(2 * buf.shape[0] + 16, np.int64)
        nb[:cnt] = buf[:cnt]
        buf = nb
    buf[cnt] = val
    return buf


@njit(cache=True, nogil=True, error_model="numpy")
def _close(s, h, radius, skin, i, j, k0, k1):
    dx = s[j, 0] - s[i, 0] + k0
    dy = s[j, 1] - s[i, 1] + k1
    lx = h[0, 0] * dx + h[0, 1] * dy
    ly = h[1, 0] * dx + h[1, 1] * dy
    c = radius[i] + radius[j] + skin
    return lx * lx + ly * ly < c * c


@njit(cache=True, nogil=True, error_model="numpy")
def candidate_keys(s, h, radius, r_cut, skin):
    """Sorted candidate keys (m,) int64 for wrapped reduced positions ``s`` (n, 2) in [0,1)."""
    n = s.shape[0]
    hh0, hh1 = cell_heights(h)
    w = 2.0 * r_cut + skin
    n0 = max(1, int(hh0 / w))
    n1 = max(1, int(hh1 / w))
    while n0 * n1 > 4 * n + 16:
        w *= 1.25
        n0 = max(1, int(hh0 / w))
        n1 = max(1, int(hh1 / w))
    cw0 = hh0 / n0
    cw1 = hh1 / n1
    ncell = n0 * n1
    cell = np.full(n, -1, np.int64)
    count = np.zeros(ncell + 1, np.int64)
    nbig = 0
    for i in range(n):
        if radius[i] > r_cut:
            nbig += 1
            continue
        c0 = min(int(s[i, 0] * n0), n0 - 1)
        c1 = min(int(s[i, 1] * n1), n1 - 1)
        cell[i] = c0 * n1 + c1
        count[cell[i] + 1] += 1
    for c in range(ncell):
        count[c + 1] += count[c]
    order = np.empty(n, np.int64)
    fill = count[:ncell].copy()
    big = np.empty(nbig, np.int64)
    b = 0
    for i in range(n):
        if cell[i] >= 0:
            order[fill[cell[i]]] = i
            fill[cell[i]] += 1
        else:
            big[b] = i
            b += 1
    buf = np.empty(8 * n + 16, np.int64)
    cnt = 0
    for i in range(n):
        ri = radius[i]
        c0 = min(int(s[i, 0] * n0), n0 - 1)
        c1 = min(int(s[i, 1] * n1), n1 - 1)
        if ri > r_cut:
            reach0 = int(np.ceil((ri + r_cut + skin) / cw0))
            reach1 = int(np.ceil((ri + r_cut + skin) / cw1))
        else:
            reach0 = 1
            reach1 = 1
        for o0 in range(-reach0, reach0 + 1):
            q0 = c0 + o0
            k0 = q0 // n0
            q0 -= k0 * n0
            for o1 in range(-reach1, reach1 + 1):
                q1 = c1 + o1
                k1 = q1 // n1
                q1 -= k1 * n1
                q = q0 * n1 + q1
                for p in range(count[q], count[q + 1]):
                    j = order[p]
                    if j == i:
                        continue
                    if ri <= r_cut and j < i:
                        continue
                    if _close(s, h, radius, skin, i, j, k0, k1):
                        if i < j:
                            buf = _push(buf, cnt, _key(i, j, k0, k1, n))
                        else:
                            buf = _push(buf, cnt, _key(j, i, -k0, -k1, n))
                        cnt += 1
    for a in range(nbig):
        i = big[a]
        for bb in range(a + 1, nbig):
            j = big[bb]
            cnt, buf = _image_pairs(s, h, radius, skin, hh0, hh1, i, j, n, buf, cnt)
    keys = np.sort(buf[:cnt])
    return keys


@njit(cache=True, nogil=True, error_model="numpy")
def _image_pairs(s, h, radius, skin, hh0, hh1, i, j, n, buf, cnt):
    cut = radius[i] + radius[j] + skin
    ds0 = s[j, 0] - s[i, 0]
    ds1 = s[j, 1] - s[i, 1]
    lo0 = int(np.floor(-cut / hh0 - ds0)) - 1
    hi0 = int(np.ceil(cut / hh0 - ds0)) + 1
    lo1 = int(np.floor(-cut / hh1 - ds1)) - 1
    hi1 = int(np.ceil(cut / hh1 - ds1)) + 1
    a, b = (i, j) if i < j else (j, i)
    sg = 1 if i < j else -1
    for k0 in range(lo0, hi0 + 1):
        for k1 in range(lo1, hi1 + 1):
            if i == j and k0 == 0 and k1 == 0:
                continue
            if _close(s, h, radius, skin, i, j, k0, k1):
                buf = _push(buf, cnt, _key(a, b, sg * k0, sg * k1, n))
                cnt += 1
    return cnt, buf


@njit(cache=True, nogil=True, error_model="numpy")
def brute_force_keys(s, h, radius, skin):
    """Reference O(N^2) candidate keys (sorted), same criterion as :func:`candidate_keys`."""
    n = s.shape[0]
    hh0, hh1 = cell_heights(h)
    buf = np.empty(8 * n + 16, np.int64)
    cnt = 0
    for i in range(n):
        for j in range(i + 1, n):
            cnt, buf = _image_pairs(s, h, radius, skin, hh0, hh1, i, j, n, buf, cnt)
    return np.sort(buf[:cnt])


@njit(cache=True, nogil=True, error_model="numpy")
def rebuild(s, h, radius, r_cut, skin, pi, pj, img, m, fs, fn, bonded, mr, s_build):
    """Rebuild the Verlet list in place, carrying contact history over by key.

    Wraps ``s`` into [0, 1) (shifting the images of the stored contacts accordingly)
    and copies it to ``s_build``.  Returns the new contact count, or ``-needed`` when
    the capacity ``pi.shape[0]`` is too small (then nothing is modified).
    """
    n = s.shape[0]
    cap = pi.shape[0]
    sw = np.empty_like(s)
    wrap = np.empty((n, 2), np.int64)
    for i in range(n):
        for a in range(2):
            w = np.floor(s[i, a])
            wrap[i, a] = np.int64(w)
            sw[i, a] = s[i, a] - w
            if sw[i, a] >= 1.0:
                sw[i, a] -= 1.0
                wrap[i, a] += 1
    old = np.empty(m, np.int64)
    for c in range(m):
        i = pi[c]
        j = pj[c]
        old[c] = _key(i, j, img[c, 0] + wrap[j, 0] - wrap[i, 0],
                      img[c, 1] + wrap[j, 1] - wrap[i, 1], n)
    perm = np.argsort(old, kind="mergesort")
    keys = candidate_keys(sw, h, radius, r_cut, skin)
    if bonded is not None:
        nb = 0
        for c in range(m):
            if bonded[c] != 0:
                nb += 1
        if nb > 0:
            ext = np.empty(keys.shape[0] + nb, np.int64)
            ext[:keys.shape[0]] = keys
            p = keys.shape[0]
            for c in range(m):
                if bonded[c] != 0:
                    ext[p] = old[c]
                    p += 1
            ext = np.sort(ext)
            u = 0
            for c in range(ext.shape[0]):
                if c == 0 or ext[c] != ext[c - 1]:
                    ext[u] = ext[c]
                    u += 1
            keys = ext[:u]
    mn = keys.shape[0]
    if mn > cap:
        return -mn
    nfs = np.zeros(mn)
    nfn = np.zeros(mn)
    nbo = np.zeros(mn, np.uint8)
    nmr = np.zeros(mn)
    q = 0
    for c in range(mn):
        while q < m and old[perm[q]] < keys[c]:
            q += 1
        if q < m and old[perm[q]] == keys[c]:
            o = perm[q]
            nfs[c] = fs[o]
            nfn[c] = fn[o]
            if bonded is not None:
                nbo[c] = bonded[o]
            if mr is not None:
                nmr[c] = mr[o]
    npi, npj, nimg = decode_keys(keys, n)
    pi[:mn] = npi
    pj[:mn] = npj
    img[:mn] = nimg
    fs[:mn] = nfs
    fn[:mn] = nfn
    if bonded is not None:
        bonded[:mn] = nbo
    if mr is not None:
        mr[:mn] = nmr
    s[:] = sw
    s_build[:] = sw
    return mn
