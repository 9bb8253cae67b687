"""femdem_rve: periodic 2D disc DEM engine (numba) for the meso scale of femdem.

Modules: params (DemParams), cell (h, F, loading path), sieve (grading), packing
(prepare_rve), neighbours (O(N) Verlet list), contact_law (force kernel), integrate
(numba step loop), engine (buffers, effect dispatch), stress (Love-Weber, P), tangent
(contact-network dP/dF), snapshot (binary format), job (run_increment, run_job), mixed
(servo biaxial), from_scene (scene mapping), runs (pure-DEM scene runners), bench (speed
benchmark).

Public entry points: :class:`femdem_rve.params.DemParams`,
:func:`femdem_rve.packing.prepare_rve`, :class:`femdem_rve.state.RveState`,
:func:`femdem_rve.snapshot.encode` / :func:`~femdem_rve.snapshot.decode`,
:func:`femdem_rve.job.run_increment`, :func:`femdem_rve.job.run_job`,
:func:`femdem_rve.mixed.run_mixed`, :func:`warmup`.
"""

from importlib.metadata import version as _version

__version__ = _version("femdem-rve")  # the repository's VERSION file, through the installed metadata

__all__ = ["warmup", "__version__"]


def warmup(effect_sets=None) -> int:
    """Compile (or load from the numba cache) every kernel variant; returns the number
    of effect sets run.  A worker calls this before announcing itself.

    effect_sets : iterable of dicts of DemParams effect flags, default all 16
        combinations of bonds / moments / viscous / local_damping.
    """
    import dataclasses
    import itertools

    import numpy as np

    from .job import run_increment
    from .packing import make_state
    from .params import DemParams
    from .tangent import contact_network_tangent

    if effect_sets is None:
        effect_sets = [
            dict(bonds=a, moments=b, viscous=c, local_damping=d)
            for a, b, c, d in itertools.product([False, True], repeat=4)
        ]
    base = DemParams(
        kn=1e6,
        E=1.0,
        rolling_beta=0.1,
        rolling_eta=0.1,
        local_alpha=0.1,
        cohesion_Pa=1.0,
        tensile_Pa=1.0,
        max_steps=10,
        fixed_steps=5,
    )
    r = np.array([1e-3, 1e-3, 1.2e-3])
    s = np.array([[0.2, 0.2], [0.2 + 2.0e-3 / 0.02, 0.2], [0.6, 0.6]])
    count = 0
    for eff in effect_sets:
        p = dataclasses.replace(base, **eff)
        st = make_state(r, s, np.eye(2) * 0.02, p)
        st, _ = run_increment(st, np.zeros((2, 2)) + 1e-6, p, mode="fixed")
        run_increment(st, np.zeros((2, 2)), dataclasses.replace(p, fixed_steps=None), mode="relax")
        contact_network_tangent(st, p)
        count += 1
    return count
