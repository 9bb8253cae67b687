"""Hard cases that must stay numerically stable (issue 9).

Each case is a function ``case_<name>(quick: bool = True) -> dict`` that runs a stress test of the
DEM engine or of the two-scale driver and returns ``{"case", "observed", "margins", ...}``
(:func:`.common.result`): ``observed`` maps threshold-free facts of the run to bools, ``margins`` the
measured figures.  The cases judge nothing: the criteria (which facts must hold, the thresholds on
the margins) live in ``tests/hard/criteria.py``, and ``tests/hard`` asserts them at the reduced size (``quick=True``);
``femdem bench hard`` (:mod:`femdem_studies.bench.hard`) runs them at full size and writes
``hard-<case>.json`` (under ``out/bench``; ``--docs``: ``bench/results``).

Modules: common (finite checks, tiny packings, a jittered bonded lattice), tension (cases 4, 5:
loss of contacts, bond avalanche), macro_rve (a tiny two-scale square), timestep (case 8), extremes
(case 9), eps_sweep (case 6), restart (case 10), rotation (case 7),
unloading (case 3, DEM element level), through_peak (case 1: the smooth biaxial two-scale test
through the peak to 10 % axial strain), unloading_macro (case 3, two-scale: the smooth biaxial test
loaded to 1 %, unloaded to 0.5 %, reloaded to 1.5 % axial strain).  Case 11 (property-based) lives in
``tests/hard/test_hard_contact_properties.py`` only.
"""

__all__ = ["CASES"]

CASES = (
    "tension-rve",
    "tension-macro",
    "avalanche-rve",
    "avalanche-macro",
    "timestep",
    "extremes",
    "eps-sweep",
    "restart",
    "rotation",
    "unloading",
    "through-peak",
    "unloading-macro",
)
