"""Side-by-side LAMMPS run on the packing of the DEM benchmark (400 discs, 1:4 grading).

Exports the femdem packing with the library's writer (as ``femdem export --format lammps
--rotate``: positions in the upper-triangular LAMMPS frame, radii, per-atom density giving
femdem's disc masses), runs ``pair_style gran/hooke/history`` (constant kn = femdem's kn of two
mean discs, kt = ks/kn kn, no damping, friction tan 18 deg), ``dimension 2``,
``fix enforce2d``, ``fix deform xy erate`` (slow simple shear), one thread, the same
time step, and parses LAMMPS' ``Loop time``.  Appends a row with ``engine: lammps`` to
``bench/results/dem-<date>.json``.  Usage: ``.venv/bin/python bench/lammps_compare.py``.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from dem_bench import BASE, _packing, bench_row  # noqa: E402
from femdem_studies.bench.dem import SHEAR_PER_STEP  # noqa: E402

from femdem_protocol.packing_lammps import format_lammps_data, restricted_frame  # noqa: E402
from femdem_rve.engine import time_step  # noqa: E402
from femdem_rve.export import packing_of_state  # noqa: E402


def _write_data(path: Path, state) -> tuple[float, float, float]:
    """The packing as a LAMMPS data file in the restricted frame (femdem_protocol.packing_lammps)."""
    packing = restricted_frame(packing_of_state(state))
    path.write_text(format_lammps_data(packing, title="femdem export"))
    h = packing.h
    return h[0, 0], h[1, 1], h[0, 1]


def run_lammps(state, steps: int, dt: float, kn: float, repeats: int = 3) -> dict:
    """Run LAMMPS ``repeats`` times; returns loop times and the median rate."""
    lmp = shutil.which("lmp") or shutil.which("lmp_serial")
    if lmp is None:
        raise RuntimeError("LAMMPS executable lmp not found")
    tmp = Path(tempfile.mkdtemp(prefix="femdem-lmp-"))
    _write_data(tmp / "pack.data", state)
    skin = 0.3 * float(state.radius.min())
    mu = float(np.tan(np.radians(18.0)))
    script = f"""
units si
dimension 2
boundary p p p
atom_style sphere
atom_modify map array
comm_modify vel yes
read_data pack.data
pair_style gran/hooke/history {kn:.17g} {0.2 * kn:.17g} 0.0 0.0 {mu:.17g} 0
pair_coeff * *
neighbor {skin:.17g} bin
neigh_modify delay 0 every 1 check yes
timestep {dt:.17g}
fix 1 all nve/sphere
fix 2 all enforce2d
fix 3 all deform 1 xy erate {SHEAR_PER_STEP / dt:.17g} remap v
thermo 0
run 100
run {steps}
"""
    (tmp / "in.bench").write_text(script)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    loops = []
    for _ in range(repeats):
        res = subprocess.run([lmp, "-in", "in.bench", "-log", "none", "-nocite"], cwd=tmp,
                             capture_output=True, text=True, env=env, timeout=900)
        ms = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms",
                        res.stdout)
        m = ms[-1] if len(ms) == 2 else None
        if m is None:
            raise RuntimeError("LAMMPS failed:\n" + res.stdout[-2000:] + res.stderr[-2000:])
        loops.append(float(m[0]))
    med = float(np.median(loops))
    return dict(loop_s=loops, particle_steps_per_s=state.n * steps / med,
                neighbor_lines=[ln for ln in res.stdout.splitlines() if "Neighbor list builds" in ln
                                or "Ave neighs/atom" in ln or "Total # of neighbors" in ln])


def main() -> int:
    state = _packing(400, "1:4")
    p = dataclasses.replace(BASE, viscous=False)
    dt = time_step(state, p)
    rmean = float(state.radius.mean())
    kn = BASE.E * rmean                       # E 2 R R / (R + R) for two mean discs
    steps = 20_000
    ours = bench_row(state, "1:4", (), steps, 3)
    lmp = run_lammps(state, steps, dt, kn)
    row = dict(engine="lammps", N=state.n, grading="1:4", effects=[], steps=steps,
               particle_steps_per_s=lmp["particle_steps_per_s"], loop_s=lmp["loop_s"],
               lammps_info=lmp["neighbor_lines"], femdem_same_run=ours["particle_steps_per_s"],
               ratio_femdem_over_lammps=ours["particle_steps_per_s"] / lmp["particle_steps_per_s"],
               date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))
    print(json.dumps(row, indent=1))
    path = Path(__file__).parent / "results" / f"dem-{_dt.date.today().isoformat()}.json"
    rows = json.loads(path.read_text()) if path.exists() else []
    rows = [r for r in rows if r.get("engine") != "lammps"] + [row]
    path.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
