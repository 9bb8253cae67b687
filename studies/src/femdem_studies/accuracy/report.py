"""The generated part of ``docs/accuracy.md``: per case a table of every setting (errors, cost,
Pareto membership), the scatter between seeds, and what did not run.

The page keeps its hand-written text: only the lines between :data:`BEGIN` and :data:`END` are
replaced (a new page gets a short stub around them).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from femdem_protocol.scene.presets import PRESETS

__all__ = ["write_report", "tables", "BEGIN", "END"]

BEGIN = "<!-- BEGIN GENERATED: femdem bench accuracy -->"
END = "<!-- END GENERATED -->"


def _f(v, fmt: str = ".3g", pct: bool = False) -> str:
    if v is None:
        return "–"
    try:
        return f"{100 * v:{fmt}} %" if pct else f"{v:{fmt}}"
    except (TypeError, ValueError):
        return str(v)


def tables(study: dict[str, Any]) -> str:
    """Markdown of the measured study."""
    lines = [
        f"Study of {study['date']} (`{study['command']}`), {study.get('workers', 0)} DEM workers "
        f"(0 = in the driver's process), {study.get('cpus')} cores, load average "
        f"{_f((study.get('load_before') or [None])[0], '.1f')} before and "
        f"{_f((study.get('load_after') or [None])[0], '.1f')} after, {_f(study.get('wall_s'), '.0f')} s in all. "
        f"Error: {study['error_measure']}; **P** = on the Pareto front of error against core-seconds.",
        "",
    ]
    for name, case in study["cases"].items():
        ref = case.get("reference")
        lines += [
            f"### {name}: {case['description']}",
            "",
            f"Reference: `{ref}`" + ("" if ref else " (did not run)") + ".",
            "",
            "| knob | setting | L2 error | L2 before peak | peak q | strain at peak | ψ | L2 vs knob's best "
            "| wall [s] | core-s | DEM steps | RVE jobs | P |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        front = set(case.get("pareto", {}).get("core_s", []))
        for r in case["runs"]:
            e, ke, c = r.get("errors") or {}, r.get("knob_errors") or {}, r.get("cost") or {}
            note = (
                ""
                if r.get("completed")
                else f" (**failed**: {(r.get('error') or (r.get('stop') or {}).get('reason') or 'not completed')[:60]})"
            )
            same = f" (= {r['same_as']})" if r.get("same_as") else ""
            lines.append(
                f"| {r['knob']} | {r['label']}{same}{note} | {_f(e.get('l2_rel'), '.2f', True)} | "
                f"{_f(e.get('l2_rel_prepeak'), '.2f', True)} | {_f(e.get('peak_q_rel'), '.2f', True)} | "
                f"{_f(e.get('strain_at_peak_abs'), '.2g')} | "
                f"{_f(e.get('dilatancy_abs_deg'), '.2g')}° | {_f(ke.get('l2_rel'), '.2f', True)} | "
                f"{_f(c.get('wall_s'), '.3g')} | {_f(c.get('core_s'), '.3g')} | {c.get('dem_steps', '–')} | "
                f"{c.get('rve_jobs', '–')} | {'**P**' if r['id'] in front else ''} |"
            )
        sc = case.get("scatter") or {}
        if sc:
            lines += [
                "",
                "Scatter between statistically equal RVEs (other seeds against seed 1): "
                + "; ".join(
                    f"{n} grains: L2 {_f(v['l2_rel_mean'], '.2f', True)}, peak q c.v. "
                    f"{_f(v['peak_q_cv'], '.2f', True)} ({len(v['seeds'])} seeds)"
                    for n, v in sc.items()
                )
                + ".",
            ]
        lines.append("")
    lines += _presets(study)
    if study.get("not_run"):
        lines += ["**Not run** (time limit): " + ", ".join(f"`{x}`" for x in study["not_run"]) + ".", ""]
    return "\n".join(lines)


def _presets(study: dict[str, Any]) -> list[str]:
    """The presets' values and their measured error and cost (the smooth case's preset runs)."""

    runs = {r["value"]: r for r in (study["cases"].get("smooth") or {}).get("runs", []) if r["knob"] == "preset"}
    base = next((r for r in (study["cases"].get("smooth") or {}).get("runs", []) if r["id"] == "base"), None)
    out = [
        "### Presets (`solver.preset`), measured on the smooth case",
        "",
        "| preset | values | L2 error | q at the end | core-s | wall [s] | DEM steps | RVE jobs | core-s / base |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, values in PRESETS.items():
        vals = ", ".join(f"{sec}.{k} = {v}" for sec, d in values.items() for k, v in d.items())
        r = runs.get(name) or {}
        e, c = r.get("errors") or {}, r.get("cost") or {}
        ratio = c["core_s"] / base["cost"]["core_s"] if (c and base and base.get("cost")) else None
        status = "" if not r or r.get("completed") else " (**failed**)"
        out.append(
            f"| `{name}`{status} | {vals} | {_f(e.get('l2_rel'), '.2f', True)} | "
            f"{_f(e.get('final_q_rel'), '.2f', True)} | {_f(c.get('core_s'), '.3g')} | "
            f"{_f(c.get('wall_s'), '.3g')} | {c.get('dem_steps', '–')} | {c.get('rve_jobs', '–')} | "
            f"{_f(ratio, '.2f')} |"
        )
    return out + [""]


def write_report(study: dict[str, Any], path: Path) -> Path:
    """Replace the generated part of the page at ``path`` (created if missing); returns ``path``."""
    path = Path(path)
    text = (
        path.read_text(encoding="utf-8")
        if path.exists()
        else ("# Accuracy against cost\n\nRegenerate with `femdem bench accuracy`.\n\n" + BEGIN + "\n" + END + "\n")
    )
    if BEGIN not in text or END not in text:
        text = text.rstrip("\n") + "\n\n" + BEGIN + "\n" + END + "\n"
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(head + BEGIN + "\n" + tables(study) + "\n" + END + tail, encoding="utf-8")
    return path
