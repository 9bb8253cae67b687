"""The one-element two-scale test scene the macro tests share: ``scenes/demo-two-scale.toml`` reduced.

(``femdem_studies.hard.restart.scene_dict`` builds the same reduction for the restart case; the
studies do not import the tests.)
"""
from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

__all__ = ["one_element_demo"]


def one_element_demo(name: str, *, uy: float, increment: float, bond_strength: float | None = None,
                     n_grains: int | None = None, output: dict | None = None) -> dict:
    """The demo scene as a plain dict (for :func:`femdem_protocol.scene.parse_scene`) reduced to one Q4
    element (4 Gauss points, RVEs of their own seeds), the top face moved by ``uy`` [m] in load steps of
    ``increment`` [-] of it (initial and largest increment). ``bond_strength`` [Pa]: bonds on
    (``physics = {bonds = true}``), cohesion = tensile strength = it; ``n_grains``: discs per RVE
    (None: the demo's); ``output``: the output table (None: the demo's)."""
    d = tomllib.loads((ROOT / "scenes" / "demo-two-scale.toml").read_text(encoding="utf-8"))
    d["name"] = name
    if bond_strength is not None:
        d["physics"] = {"bonds": True}
        d["material"]["contact"].update(cohesion=bond_strength, tensile_strength=bond_strength)
    if n_grains is not None:
        d["material"].update(n_grains=n_grains)
    d["macro"]["element"] = "Q4"
    d["macro"]["mesh"].update(nx=1, ny=1)
    d["macro"]["material"] = {"model": "rve", "seeds": "per-gauss-point"}
    for bc in d["macro"]["displacements"]:
        if bc["face"] == "top":
            bc["uy"] = uy
    d["solver"]["macro"].update(initial_increment=increment, max_increment=increment)
    if output is not None:
        d["output"] = output
    return d
