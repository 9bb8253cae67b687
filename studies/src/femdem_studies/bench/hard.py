"""``femdem bench hard``: the hard cases of issue 9 at full size (``--quick``: the test sizes).

Every case of :mod:`femdem_studies.hard` runs once; its record (observed facts and measured margins) is
written to ``<out>/hard-<case>.json`` and the figure of the ε sweep to ``<figures>/hard-eps-sweep.png``
(``femdem bench hard``: ``out/bench`` and ``out/bench/figures``; ``--docs``: ``bench/results`` and
``docs/figures``).  ``docs/stability.md`` lists the cases and their margins.
"""

from __future__ import annotations

import time
from pathlib import Path

from femdem_macro.run_record import write_study_json
from femdem_protocol import progress

from ..hard import CASES
from ..hard.eps_sweep import case_eps_sweep
from ..hard.extremes import case_extremes
from ..hard.restart import case_restart
from ..hard.rotation import case_rotation
from ..hard.tension import case_avalanche_macro, case_avalanche_rve, case_tension_macro, case_tension_rve
from ..hard.through_peak import case_through_peak
from ..hard.timestep import case_timestep
from ..hard.unloading import case_unloading
from ..hard.unloading_macro import case_unloading_macro

__all__ = ["run_hard_bench", "CASE_FUNCTIONS"]


def _cases():
    return {
        "tension-rve": case_tension_rve,
        "tension-macro": case_tension_macro,
        "avalanche-rve": case_avalanche_rve,
        "avalanche-macro": case_avalanche_macro,
        "timestep": case_timestep,
        "extremes": case_extremes,
        "eps-sweep": case_eps_sweep,
        "restart": case_restart,
        "rotation": case_rotation,
        "unloading": case_unloading,
        "through-peak": case_through_peak,
        "unloading-macro": case_unloading_macro,
    }


CASE_FUNCTIONS = CASES  # run order


def run_hard_bench(quick: bool, out_dir, *, figure_dir=None, only=None) -> dict:
    """Run the hard cases; write ``out_dir/hard-<case>.json``; returns ``{"quick", "wall_s": {case: wall
    time [s]}}``.  The records are not judged here: their criteria are the tests' (tests/hard/criteria.py).

    Parameters
    ----------
    quick : the reduced sizes of ``tests/hard`` (else the full sizes).
    out_dir : folder of the JSON files.
    figure_dir : folder of the ε-sweep figure (default ``out_dir``).
    only : iterable of case names to run (default all).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figure_dir = Path(figure_dir) if figure_dir is not None else out_dir
    figure_dir.mkdir(parents=True, exist_ok=True)
    funcs = _cases()
    summary: dict = {"quick": bool(quick), "wall_s": {}}
    for name in only or CASE_FUNCTIONS:
        t0 = time.perf_counter()
        bar = progress.current()
        if bar is not None:
            bar.set_info(name)
        if name == "eps-sweep":
            res = funcs[name](quick, figure=str(Path(figure_dir) / "hard-eps-sweep.png"))
        else:
            res = funcs[name](quick)
        res["quick"] = bool(quick)
        res["command"] = "femdem bench hard" + (" --quick" if quick else "")
        res["date"] = time.strftime("%Y-%m-%d", time.gmtime())
        write_study_json(out_dir / f"hard-{name}.json", res, default=str)
        summary["wall_s"][name] = round(time.perf_counter() - t0, 2)
        progress.log(f"  {name}: recorded ({summary['wall_s'][name]:.1f} s)")
        progress.advance(info=name)
    return summary
