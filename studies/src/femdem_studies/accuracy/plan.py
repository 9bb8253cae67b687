"""What the accuracy study runs: three cases, each a base scene (the defaults of the study), a
reference (every knob at its most accurate value) and one sweep per knob with the other knobs at
the base value.

Cases (scenes in ``scenes/``, reduced so that the full study takes tens of minutes on 2 cores):

* ``dem`` — the pure DEM biaxial test (``biaxial-dem.toml``) of a 2–8 mm RVE (a narrower grading
  than the scene's 0.5–16 mm, so that a 100-grain cell is still several d_max wide), through the
  peak; knobs: RVE size with several seeds, axial strain per DEM step (the inertial number), time
  step safety factor.
* ``smooth`` — the two-scale biaxial test, smooth platen (``biaxial-two-scale-smooth.toml``): one Q8
  element (the deformation is homogeneous: its 4 Gauss points share one mirror-pair RVE history of
  100 grains, as the scene does), through the peak to 5 % axial strain with the scene's Newton
  (Broyden-corrected forward tangent, trust region, ‖R‖ ≤ 0.5 %); knobs: tangent, relaxation,
  sub-steps per increment, dt safety factor, load increments, Newton tolerance, seeds, presets.
* ``frictional`` — the heterogeneous two-scale test with a frictional platen, to 5 %; knob: the mesh
  (1, 4, 16 elements, every Gauss point its own RVE). Its reference is the finest mesh of the sweep.

Overrides are dotted keys into the scene's TOML table (``macro.displacements.2.uy``); the value
:data:`DELETE` removes a key (the presets need the scene's own solver values removed).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from femdem_protocol.scene.solver import DemSolver

__all__ = ["Setting", "Case", "study_plan", "DELETE", "TWO_SCALE_STRAIN"]

DELETE = object()

#: Axial strain of the two-scale cases (full, quick) [-]; the quarter specimen is 0.1 m high. The
#: full and quick studies go through the peak (100-grain RVEs of 2-8 mm peak at 2-3 %).
TWO_SCALE_STRAIN = {"full": 0.05, "quick": 0.03, "tiny": 0.002}
STEP_STRAIN = 0.002  # axial strain per macro step at the base setting [-]


@dataclass(frozen=True)
class Setting:
    """One measured setting: ``knob`` swept to ``value`` (``label`` for tables)."""

    knob: str
    label: str
    value: Any
    overrides: dict[str, Any] = field(default_factory=dict)
    knob_reference: bool = False  # the sweep's most accurate value (the knob's own reference)


@dataclass(frozen=True)
class Case:
    """A base scene with its reference and sweeps."""

    name: str
    scene: str
    description: str
    base: dict[str, Any]
    reference: dict[str, Any]
    settings: tuple[Setting, ...]
    reference_is_finest: str | None = None  # knob whose most accurate member is the reference


_NO_FILES = {"output.vtk": False, "output.figures": False}
_GRADING = {"material.d_min": 2.0e-3, "material.d_max": 8.0e-3}


def _dt_base() -> float:
    """The schema's default DEM time-step safety factor (the study's base value) [-]."""

    return float(DemSolver().dt_safety)


def _dem_case(size: str) -> Case:
    full, tiny = size == "full", size == "tiny"
    strain = {"full": 0.03, "quick": 0.025, "tiny": 0.004}[size]
    sps0 = 1.0e-7 if full else 2.0e-7
    dt0 = _dt_base()
    base = {
        **_NO_FILES,
        **_GRADING,
        "material.n_grains": 400 if full else 100,
        "loading.axial_strain": strain,
        "loading.strain_per_step": sps0,
        "loading.record_every": 5.0e-4 if not tiny else 2.0e-4,
    }
    sizes = (100, 200, 400, 800, 1600) if full else ((100, 200) if size == "quick" else (100,))
    sps = (8e-7, 4e-7, 2e-7, 1e-7, 5e-8) if full else ((4e-7, 2e-7, 1e-7) if size == "quick" else (4e-7,))
    dts = (0.9, 0.35, 0.7) if full else ((0.9, 0.3) if size == "quick" else ())

    def dt_over(v: float, s: float) -> dict[str, float]:
        # the same physical loading rate (so the same inertial number) integrated with another step
        return {"solver.dem.dt_safety": v, "loading.strain_per_step": s * v / dt0}

    # the reference: the largest RVE at the finest loading rate and time step (full study: 1600
    # grains, ~125 core-seconds)
    ref_n = sizes[-1]
    ref = (
        {"material.n_grains": ref_n, **dt_over(min(dts), min(sps))} if not tiny else {"loading.strain_per_step": 1.0e-7}
    )
    # cheap sweeps first, the large RVEs last: a study stopped by its time limit keeps the most
    st: list[Setting] = []
    for v in sps:
        st.append(
            Setting(
                "axial strain per DEM step",
                f"{v:g}",
                v,
                {"loading.strain_per_step": v},
                knob_reference=v == min(sps) and not tiny,
            )
        )
    for v in dts:
        st.append(
            Setting("dt safety factor", f"{v:g} (same strain rate)", v, dt_over(v, sps0), knob_reference=v == min(dts))
        )
    seeds = {100: 3, 200: 3, 400: 2, 800: 2, 1600: 1} if full else {n: 1 if tiny else 2 for n in sizes}
    for n in sizes:
        for s in range(1, seeds[n] + 1):
            st.append(
                Setting(
                    "RVE size",
                    f"{n} grains, seed {s}",
                    n,
                    {"material.n_grains": n, "material.seed": s},
                    knob_reference=(n == ref_n and s == 1),
                )
            )
    return Case(
        "dem",
        "biaxial-dem.toml",
        f"pure DEM biaxial, 2-8 mm grains, to {100 * strain:g} % axial strain",
        base,
        ref,
        tuple(st),
    )


def _increment(strain_per_step: float, total: float) -> dict[str, float]:
    f = strain_per_step / total
    return {"solver.macro.initial_increment": f, "solver.macro.max_increment": f}


#: The schema default of ``solver.dem.strain_per_step``: 200 DEM sub-steps per 0.2 % increment [-]
_SMOOTH_SPS = 1.0e-5
#: The smooth case's base ``solver.dem.fixed_steps`` per study size
_SMOOTH_FIXED_STEPS = {"full": 1000, "quick": 500, "tiny": 200}


def _dt_over(v: float, sps: float, fixed: int) -> dict[str, Any]:
    """Overrides for DEM time-step safety factor ``v`` at the same physical loading rate and
    relaxation time as ``sps`` [-] per step and ``fixed`` steps at the base factor."""
    dt0 = _dt_base()
    return {
        "solver.dem.dt_safety": v,
        "solver.dem.strain_per_step": sps * v / dt0,
        "solver.dem.fixed_steps": int(round(fixed * dt0 / v)),
    }


def _smooth_base(size: str, total: float) -> dict[str, Any]:
    """The smooth case's base scene overrides, to axial strain ``total`` [-]."""
    return {
        **_NO_FILES,
        **_GRADING,
        "material.n_grains": 100,
        "macro.mesh.nx": 1,
        "macro.mesh.ny": 1,
        "macro.displacements.2.uy": -0.1 * total,
        **_increment(STEP_STRAIN, total),
        "solver.dem.relaxation": "fixed",
        "solver.dem.fixed_steps": _SMOOTH_FIXED_STEPS[size],
        "solver.dem.strain_per_step": _SMOOTH_SPS,
        "solver.macro.tangent": "forward",
        "solver.macro.epsilon": 2.0e-5,
        # the scene's Newton through the peak: ‖R‖ ≤ 0.5 % of the force scale, 15 iterations, Broyden
        # updates and the trust region; the scene's shared mirror-pair history (one RVE evaluation
        # for the element's 4 identical Gauss points)
        "solver.macro.tolerance": 5.0e-3,
        "solver.macro.max_iterations": 15,
    }


def _smooth_reference(size: str, total: float) -> dict[str, Any]:
    """The smooth case's reference overrides (every knob at its most accurate value)."""
    if size == "tiny":
        return {
            "solver.macro.tangent": "central",
            "solver.macro.epsilon": 1.0e-5,
            "solver.macro.tolerance": 1.0e-4,
            "solver.dem.fixed_steps": 400,
        }
    full = size == "full"
    # Newton tolerance 1e-3, not tighter: 1e-4 is below the RVEs' noise floor from about 1 % axial
    # strain on (measured before the peak: the steps are cut to 0.01 % and the run crawls)
    return {
        "solver.macro.tangent": "central",
        "solver.macro.epsilon": 1.0e-5,
        "solver.macro.tolerance": 1.0e-3,
        **_increment(STEP_STRAIN / 2, total),
        **_dt_over(0.35, sps=1.0e-6 if full else 2.0e-6, fixed=4000 if full else 1000),
    }


class _Sweeps:
    """The settings of a case in the order added; with ``full``, the settings added with
    ``later=True`` run after every knob's first values (:meth:`ordered`)."""

    def __init__(self, full: bool) -> None:
        self.full = full
        self.settings: list[Setting] = []
        self.second: set[int] = set()  # indices of the settings run last

    def add(self, knob, label, value, over, kr=False, later=False) -> None:
        """Append a :class:`Setting` (``kr``: the knob's reference; ``later``: run it last)."""
        if later and self.full:
            self.second.add(len(self.settings))
        self.settings.append(Setting(knob, label, value, over, knob_reference=kr))

    def ordered(self) -> tuple[Setting, ...]:
        st, second = self.settings, self.second
        return tuple([s for i, s in enumerate(st) if i not in second] + [s for i, s in enumerate(st) if i in second])


def _add_tangents(sw: _Sweeps, size: str) -> None:
    """Forward and central difference tangents over ε, modified Newton and the contact network."""
    full, quick = size == "full", size == "quick"
    fwd = (1e-7, 1e-6, 1e-5, 2e-5, 1e-4, 1e-3, 1e-2) if full else ((2e-5, 1e-3) if quick else (2e-5,))
    cen = (1e-7, 1e-5, 1e-3, 1e-2) if full else ((1e-5,) if quick else ())
    for e in fwd:
        sw.add(
            "tangent",
            f"forward, ε = {e:g}",
            e,
            {"solver.macro.tangent": "forward", "solver.macro.epsilon": e},
            later=e in (1e-6, 1e-5, 1e-4),
        )
    for e in cen:
        sw.add(
            "tangent",
            f"central, ε = {e:g}",
            e,
            {"solver.macro.tangent": "central", "solver.macro.epsilon": e},
            kr=e == 1e-5,
            later=e != 1e-5,
        )
    sw.add("tangent", "modified Newton (forward, ε = 2e-05)", 2e-5, {"solver.macro.modified_newton": True})
    sw.add("tangent", "contact-network", None, {"solver.macro.tangent": "contact-network"})


def _add_relaxations(sw: _Sweeps, full: bool) -> None:
    """Fixed DEM relaxation step counts and (full study) relaxation to a tolerance."""
    relax = (250, 500, 1000, 2000, 4000) if full else (250, 500, 1000)
    for n in relax:
        sw.add(
            "relaxation",
            f"fixed {n} DEM steps",
            n,
            {"solver.dem.fixed_steps": n},
            kr=n == relax[-1],
            later=n in (500, 2000),
        )
    for tol in (1e-2,) if full else ():
        sw.add(
            "relaxation",
            f"to tolerance {tol:g}",
            tol,
            {"solver.dem.relaxation": "tolerance", "solver.dem.unbalanced_tol": tol, "solver.dem.stress_tol": tol},
            later=True,
        )


def _add_dem_steps(sw: _Sweeps, size: str) -> None:
    """Sub-steps per increment and the DEM time-step safety factor."""
    full = size == "full"
    subs = (1e-4, 3e-5, 1e-5, 3e-6, 1e-6) if full else (1e-4, 1e-5)
    for v in subs:
        sw.add(
            "sub-steps per increment",
            f"{STEP_STRAIN / v:.0f} per {100 * STEP_STRAIN:g} % step ({v:g} per DEM step)",
            STEP_STRAIN / v,
            {"solver.dem.strain_per_step": v},
            kr=v == min(subs),
            later=v in (3e-5, 3e-6),
        )
    dts = (0.9, 0.7, 0.35, 0.25) if full else (0.9, 0.35)
    for v in dts:
        sw.add(
            "dt safety factor",
            f"{v:g} (same strain rate and relaxation time)",
            v,
            _dt_over(v, _SMOOTH_SPS, _SMOOTH_FIXED_STEPS[size]),
            kr=v == min(dts),
            later=v in (0.7, 0.35),
        )


def _add_macro_steps(sw: _Sweeps, full: bool, total: float) -> None:
    """Load increments and the Newton tolerance."""
    for s in (2 * STEP_STRAIN, STEP_STRAIN / 2, STEP_STRAIN / 4) if full else (STEP_STRAIN / 2,):
        sw.add(
            "load increment",
            f"{100 * s:g} % per step",
            s,
            _increment(s, total),
            kr=s == (STEP_STRAIN / 4 if full else STEP_STRAIN / 2),
            later=s == STEP_STRAIN / 2,
        )
    tols = (2e-2, 1e-2, 2e-3, 1e-3) if full else (1e-2,)
    for tol in tols:
        sw.add("Newton tolerance", f"{tol:g}", tol, {"solver.macro.tolerance": tol}, kr=tol == 1e-3, later=tol == 2e-3)


def _add_seeds_and_presets(sw: _Sweeps, full: bool) -> None:
    """Other seeds (the scatter) and the solver presets (the scene's own solver values removed)."""
    for s in (2, 3) if full else (2,):
        sw.add("seed (scatter)", f"seed {s}", s, {"material.seed": s})
    for p in ("fast", "default", "accurate"):
        over = {
            "solver.dem": DELETE,
            "solver.macro.tangent": DELETE,
            "solver.macro.epsilon": DELETE,
            "solver.macro.tolerance": DELETE,
            "solver.macro.max_iterations": DELETE,
            "solver.preset": p,
        }
        sw.add("preset", p, p, over)


def _smooth_case(size: str) -> Case:
    """The two-scale smooth-platen case of :func:`study_plan` for ``size``."""
    full = size == "full"
    total = TWO_SCALE_STRAIN[size]
    base = _smooth_base(size, total)
    ref = _smooth_reference(size, total)
    sw = _Sweeps(full)
    _add_tangents(sw, size)
    if size == "tiny":
        return Case(
            "smooth",
            "biaxial-two-scale-smooth.toml",
            "two-scale biaxial, smooth platen (tiny)",
            base,
            ref,
            tuple(sw.settings),
        )
    _add_relaxations(sw, full)
    _add_dem_steps(sw, size)
    _add_macro_steps(sw, full, total)
    _add_seeds_and_presets(sw, full)
    return Case(
        "smooth",
        "biaxial-two-scale-smooth.toml",
        f"two-scale biaxial, smooth platen, 1 Q8 element, 100-grain RVEs, to {100 * total:g} % axial strain",
        base,
        ref,
        sw.ordered(),
    )


def _frictional_case(size: str) -> Case:
    total = TWO_SCALE_STRAIN[size]
    smooth = _smooth_case(size)
    base = dict(smooth.base, **{"macro.displacements.2.uy": -0.1 * total, **_increment(STEP_STRAIN, total)})
    base.pop("macro.mesh.nx")
    base.pop("macro.mesh.ny")
    # 8 x 8 (256 RVEs of their own) through the peak to 5 % would take about an hour alone
    meshes = (1, 2, 4) if size == "full" else (1, 2)
    st = tuple(
        Setting(
            "mesh",
            f"{n * n} elements ({n}×{n})",
            n * n,
            {"macro.mesh.nx": n, "macro.mesh.ny": n},
            knob_reference=n == meshes[-1],
        )
        for n in meshes
    )
    return Case(
        "frictional",
        "biaxial-two-scale-frictional.toml",
        f"two-scale biaxial, frictional platen, 100-grain RVEs, to {100 * total:g} % axial strain; "
        "reference: the finest mesh",
        base,
        {},
        st,
        reference_is_finest="mesh",
    )


def study_plan(size: str = "full") -> list[Case]:
    """The cases of the study: ``size`` is 'full', 'quick' (a few minutes) or 'tiny' (the test)."""
    if size not in ("full", "quick", "tiny"):
        raise ValueError(f"size must be 'full', 'quick' or 'tiny', got {size!r}")
    cases = [_dem_case(size), _smooth_case(size)]
    if size != "tiny":
        cases.append(_frictional_case(size))
    return cases
