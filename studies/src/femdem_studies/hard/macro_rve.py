"""A tiny two-scale problem: a unit square of 2 x 1 Q4 elements (8 Gauss points sharing one RVE)."""

from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path

from femdem_macro.fe import DisplacementBC, NewtonSettings, Problem, SteppingSettings, rectangle, roller, run
from femdem_macro.materials.rve import RveMaterial
from femdem_macro.rve_backends import InProcessBackend
from femdem_protocol.keys import snapshot_key
from femdem_protocol.store import open_store
from femdem_rve.from_scene import params_to_dict
from femdem_rve.snapshot import encode

__all__ = ["run_rve_square", "rve_material"]


@contextlib.contextmanager
def rve_material(state, params, n_gp: int, *, tangent: str = "forward", workdir=None):
    """An RveMaterial of ``n_gp`` points sharing ``state``, on an InProcessBackend and a local store
    (a temporary folder unless ``workdir``); closed on exit."""

    with contextlib.ExitStack() as stack:
        if workdir is None:
            workdir = stack.enter_context(tempfile.TemporaryDirectory(prefix="femdem-hard-"))
        store = open_store(f"local:{Path(workdir) / 'store'}")
        run_id = "hard"
        key = snapshot_key(run_id, 0, 0, "init")
        store.put(key, encode(state))
        store.commit(run_id, {g: key for g in range(n_gp)}, 0)
        backend = InProcessBackend(store, run_id)
        stack.callback(backend.close)
        yield RveMaterial(backend, [key] * n_gp, tangent=tangent, run=run_id, params=params_to_dict(params))


def run_rve_square(
    state,
    params,
    strain_x: float,
    strain_y: float,
    *,
    t_end: float = 1.0,
    dt: float = 0.25,
    dt_min: float = 0.02,
    rtol: float = 1e-3,
    tangent: str = "forward",
    workdir=None,
):
    """Stretch a unit square (rollers left/bottom, displaced right/top) made of RVE material.

    ``rtol`` is the Newton residual tolerance: the RVE stress carries relaxation noise of the order
    of ``tol_stress``, so it cannot be much smaller than that.  Returns ``(results, material)`` of
    :func:`femdem_macro.fe.run`; exceptions propagate.
    """

    mesh = rectangle(1.0, 1.0, 2, 1, "quad4")
    with rve_material(state, params, 8, tangent=tangent, workdir=workdir) as mat:
        bcs = (
            roller("left", 0)
            + roller("bottom", 1)
            + [DisplacementBC("right", 0, strain_x), DisplacementBC("top", 1, strain_y)]
        )
        prob = Problem(
            mesh,
            mat,
            bcs,
            newton=NewtonSettings(rtol=rtol, atol=1e-6, max_iter=12),
            stepping=SteppingSettings(t_end=t_end, dt=dt, dt_max=dt, dt_min=dt_min, grow=1.0),
        )
        res = run(prob)
    return res, mat
