"""The slow end of the concrete loading-velocity study (paper Fig. 7), run on demand.

`femdem reproduce concrete` sweeps the platen velocity over the paper's whole range, down to
0.0025 mm/s, in one process. This script runs one velocity on its own (one process per case, e.g.
to time a slow run or to try a velocity outside the sweep) and merges such runs with a study's
sweep into the strength-against-velocity figure. Same specimen and parameters as the study's velocity sweep
(`femdem_studies.reproduce.concrete.uniaxial_case`, d_min = 4 mm, dynamic mode, stop after the
stress fell to half of the peak).

Usage::

    .venv/bin/python bench/concrete_slow_velocity.py MODE VELOCITY_M_PER_S [--out DIR]
    .venv/bin/python bench/concrete_slow_velocity.py figure [--study bench/results/concrete-DATE.json]

The first writes ``concrete-velocity-<mode>-<v in mm/s>mms.json`` (summary, the stress-strain
curve, the command, date and software versions) into ``bench/results`` (or DIR). ``figure`` merges
the study's velocity sweep with every such file and draws strength against velocity,
``docs/figures/concrete-strength-velocity.png``, printing the merged table.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

RESULTS = Path(__file__).parent / "results"
D_MIN = 4e-3  # m: the velocity sweep's grading (reproduce_concrete)


def run(mode: str, velocity: float, out_dir: Path = RESULTS) -> Path:
    """One uniaxial test at ``velocity`` [m/s]; returns the JSON written."""
    from femdem_studies.concrete.cases import public_fields, uniaxial_case
    from femdem_macro.run_record import software_versions
    from femdem_protocol.run_files import write_json_atomic

    if mode not in ("compression", "tension"):
        raise ValueError(f"mode: expected 'compression' or 'tension', got {mode!r}")
    if not velocity > 0:
        raise ValueError(f"velocity: must be > 0 m/s, got {velocity!r}")
    t0 = time.perf_counter()
    c = uniaxial_case(mode, D_MIN, velocity=velocity, keep=True)
    res = c["_res"]
    doc = {"case": public_fields(c), "curve": {"strain": res.strain.tolist(), "stress": res.stress.tolist()},
           "wall_s": time.perf_counter() - t0, "date": _dt.datetime.now(_dt.timezone.utc).isoformat(),
           "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]), "versions": software_versions()}
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"concrete-velocity-{mode}-{velocity * 1e3:g}mms.json"
    write_json_atomic(path, doc)
    return path


def figure(study: Path | None = None, out: Path = Path("docs/figures/concrete-strength-velocity.png"),
           results: Path = RESULTS) -> Path:
    """Strength against velocity from the latest study (or ``study``) and the slow runs."""
    import json

    from femdem_studies.concrete.plots import plot_strength_velocity

    study = study or sorted(p for p in results.glob("concrete-2*.json"))[-1]
    doc = json.loads(Path(study).read_text())
    rows: dict[str, dict[float, tuple]] = {"compression": {}, "tension": {}}
    for mode in rows:
        for c in doc["velocity"][mode]:
            rows[mode][c["velocity"]] = (c["peak_stress"], c["strain_at_peak"], c["steps"], study.name)
    for path in sorted(results.glob("concrete-velocity-*mms.json")):
        c = json.loads(path.read_text())["case"]
        rows[c["mode"]][c["velocity"]] = (c["peak_stress"], c["strain_at_peak"], c["steps"], path.name)
    for mode, r in rows.items():
        for v in sorted(r):
            pk, ep, steps, src = r[v]
            print(f"{mode:12s} {v * 1e3:10g} mm/s  {pk / 1e6:7.3f} MPa  {ep * 1e3:6.3f} per mille  "
                  f"{steps:>10d} steps  {src}")
    return plot_strength_velocity({m: [(v, r[v][0]) for v in r] for m, r in rows.items()}, out)


def main(argv=None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["figure"]:
        fp = argparse.ArgumentParser(prog="concrete_slow_velocity.py figure")
        fp.add_argument("--study", type=Path, default=None)
        fa = fp.parse_args(argv[1:])
        print(f"wrote {figure(fa.study)}")
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("compression", "tension"))
    ap.add_argument("velocity", type=float, help="platen velocity [m/s]")
    ap.add_argument("--out", type=Path, default=RESULTS)
    a = ap.parse_args(argv)
    if not a.velocity > 0:  # before the specimen is prepared (minutes)
        ap.error(f"velocity: must be > 0 m/s, got {a.velocity!r}")
    path = run(a.mode, a.velocity, a.out)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
