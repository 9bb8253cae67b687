"""Named slots of the kernels' counter and statistics arrays.

The kernels report through small flat arrays (numba writes them in place and a resumed call reads
them back); these integer constants name their entries.  Numba reads module-level integers as
compile-time constants, so ``counters[STEP]`` compiles to ``counters[0]``.

Periodic cell, :func:`femdem_rve.integrate.run_loop`:

* ``counters`` int64 (:data:`N_COUNTERS`,): :data:`STEP` steps done, :data:`REBUILDS` neighbour-list
  builds, :data:`RESUME` 1 when the next call resumes a step whose rebuild overflowed,
  :data:`N_REC` records written, :data:`CONVERGED` 1 when a stopping test passed, :data:`BROKEN` bonds
  broken, :data:`NEED` buffer size needed on overflow (or the ``REBUILD_*`` code on a state error),
  :data:`M` contacts in use;
* ``stats`` float64 (:data:`N_STATS`,): :data:`UNBALANCED` force ratio [-], :data:`SIG` ... ``SIG + 3``
  the stress ``[s_xx, s_xy, s_yx, s_yy]`` [Pa], :data:`N_ACTIVE` active contacts, :data:`LDT` ...
  ``LDT + 3`` ``L dt`` of a step to resume, :data:`SIG_PREV` ... ``SIG_PREV + 3`` the stress of the last
  relaxation check [Pa];
* the force kernel's sums ``out`` float64 (:data:`N_OUT`,): :data:`OUT_S` ... ``OUT_S + 3`` sums of
  ``f (x) l`` [N m/m], :data:`OUT_FSUM` ``sum |f_c|`` [N/m], :data:`OUT_ACTIVE` active contacts,
  :data:`OUT_BROKEN` bonds broken (accumulated), one spare slot.

Bounded specimen, :func:`femdem_rve.specimen.kernel.run_specimen_loop`, ``counters`` int64
(:data:`SPEC_N_COUNTERS`,): :data:`SPEC_STEP`, :data:`SPEC_M` contacts in use, :data:`SPEC_REBUILDS`,
:data:`SPEC_BROKEN`, :data:`SPEC_NEEDED` buffer size needed on overflow, :data:`SPEC_OVERFLOW` (spare).
"""

from __future__ import annotations

__all__ = [
    "STEP",
    "REBUILDS",
    "RESUME",
    "N_REC",
    "CONVERGED",
    "BROKEN",
    "NEED",
    "M",
    "N_COUNTERS",
    "UNBALANCED",
    "SIG",
    "N_ACTIVE",
    "LDT",
    "SIG_PREV",
    "N_STATS",
    "OUT_S",
    "OUT_FSUM",
    "OUT_ACTIVE",
    "OUT_BROKEN",
    "N_OUT",
    "SPEC_STEP",
    "SPEC_M",
    "SPEC_REBUILDS",
    "SPEC_BROKEN",
    "SPEC_NEEDED",
    "SPEC_OVERFLOW",
    "SPEC_N_COUNTERS",
]

# periodic cell: counters (int64)
STEP = 0
REBUILDS = 1
RESUME = 2
N_REC = 3
CONVERGED = 4
BROKEN = 5
NEED = 6
M = 7
N_COUNTERS = 8

# periodic cell: stats (float64); SIG, LDT and SIG_PREV start blocks of 4 (row-major 2x2)
UNBALANCED = 0
SIG = 1
N_ACTIVE = 5
LDT = 6
SIG_PREV = 10
N_STATS = 14

# periodic cell: the force kernel's sums (float64)
OUT_S = 0
OUT_FSUM = 4
OUT_ACTIVE = 5
OUT_BROKEN = 6
N_OUT = 8

# bounded specimen: counters (int64)
SPEC_STEP = 0
SPEC_M = 1
SPEC_REBUILDS = 2
SPEC_BROKEN = 3
SPEC_NEEDED = 4
SPEC_OVERFLOW = 5
SPEC_N_COUNTERS = 6
