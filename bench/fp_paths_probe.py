"""Which float64 operations of numpy / scipy give other last bits when a host's code paths change.

Each operation is hashed (sha256 of its result's bytes) in a child process per switch and compared with
the plain child: glibc's libm variant (``GLIBC_TUNABLES``), numpy's SIMD loops
(``NPY_DISABLE_CPU_FEATURES``), OpenBLAS' kernels (``OPENBLAS_CORETYPE``). The table in
docs/reproducibility.md ("What was host-dependent") is this script's output on the session-10 host.

Run:  .venv/bin/python bench/fp_paths_probe.py
"""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys


def probe() -> dict[str, str]:
    import numpy as np
    import scipy.linalg as sla
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    rng = np.random.default_rng(1)
    out: dict[str, str] = {}

    def h(name, a):
        out[name] = hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()[:12]

    A, B = rng.random((500, 2, 2)), rng.random((500, 2, 2))
    h("2x2 @", np.array([a @ b for a, b in zip(A, B)]))
    h("batched np.matmul", np.matmul(A, B))
    h("np.linalg.inv 2x2", np.linalg.inv(A))
    h("np.linalg.det 2x2", np.linalg.det(A))
    x, y = rng.random(3000), rng.random(3000)
    h("1-D @", np.array([x @ y]))
    h("np.linalg.norm", np.array([np.linalg.norm(x)]))
    h("np.sum", np.array([x.sum()]))
    h("np.einsum", np.einsum("eij,ejk->eik", rng.random((40, 8, 40)), rng.random((40, 40, 3))))
    M = rng.random((60, 60)) + 60 * np.eye(60)
    h("np.linalg.solve", np.linalg.solve(M, x[:60]))
    h("scipy lu_factor/lu_solve", sla.lu_solve(sla.lu_factor(M), x[:60]))
    K = (sp.random(800, 800, density=0.01, random_state=2) + sp.eye(800) * 5).tocsc()
    h("scipy splu", spla.splu(K, permc_spec="COLAMD").solve(x[:800]))
    h("sparse mat-vec", K @ x[:800])
    for name, f in (("np.exp", lambda: np.exp(5 * x)), ("np.log", lambda: np.log(x)), ("np.sin", lambda: np.sin(7 * x)),
                    ("np.cos", lambda: np.cos(7 * x)), ("np.tan", lambda: np.tan(x)), ("np.arctan2", lambda: np.arctan2(x, y)),
                    ("x ** 0.37", lambda: x ** 0.37), ("x ** 3.0", lambda: x ** 3.0), ("np.hypot", lambda: np.hypot(x, y)),
                    ("np.geomspace", lambda: np.geomspace(0.5e-3, 16e-3, 4097)), ("np.sqrt", lambda: np.sqrt(x)),
                    ("division", lambda: x / y)):
        h(name, f())
    import math
    h("math.exp/sin/cos/pow", np.array([[math.exp(v), math.sin(v), math.cos(v), v ** 0.37] for v in 10 * x]))
    return out


def _npy_features() -> str:
    from numpy._core._multiarray_umath import __cpu_dispatch__
    return " ".join(__cpu_dispatch__)


SWITCHES = {
    "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-FMA,-AVX2,-AVX512F,-AVX",
    "NPY_DISABLE_CPU_FEATURES": None,   # every dispatched feature
    "OPENBLAS_CORETYPE=Prescott": "Prescott", "OPENBLAS_CORETYPE=Nehalem": "Nehalem",
    "OPENBLAS_CORETYPE=Sandybridge": "Sandybridge", "OPENBLAS_CORETYPE=SkylakeX": "SkylakeX",
}


def main() -> None:
    if "--child" in sys.argv:
        print(json.dumps(probe()))
        return

    def child(env):
        p = subprocess.run([sys.executable, __file__, "--child"], env={**os.environ, **env}, capture_output=True,
                           text=True, timeout=300, check=True)
        return json.loads(p.stdout)

    plain = child({})
    differs: dict[str, list[str]] = {k: [] for k in plain}
    for label, value in SWITCHES.items():
        var = label.split("=")[0]
        got = child({var: value if value is not None else _npy_features()})
        for k in plain:
            if got[k] != plain[k]:
                differs[k].append(label)
    for k, v in differs.items():
        print(f"{k:28s} {', '.join(v) if v else 'none'}")


if __name__ == "__main__":
    main()
