"""Bitwise comparison of a run through the containers with the embedded run's results.json."""
from __future__ import annotations

__all__ = ["assert_curve_equal", "assert_results_equal", "assert_steps_complete"]

COLUMNS = ("load_factor", "axial_strain", "deviatoric_stress", "volumetric_strain")


def assert_curve_equal(points: list[dict], reference: dict) -> None:
    """REST curve points (``GET /v1/runs/{id}/curve``) equal the reference curve arrays bit for bit.

    The reference curve holds the initial state first (index 0), then one entry per converged
    step; JSON floats round-trip exactly (repr), so ``==`` on the parsed floats is bitwise.
    """
    curve = reference["curve"]
    n = len(reference["steps"])
    assert [p["step"] for p in points] == list(range(1, n + 1)), [p["step"] for p in points]
    for col in COLUMNS:
        got = [p[col] for p in points]
        want = curve[col][len(curve[col]) - n:]
        assert got == want, f"curve column {col} differs:\n{got}\n{want}"


def assert_results_equal(doc: dict, reference: dict) -> None:
    """The container run's results.json: the same curve arrays and per-step Gauss-point P."""
    assert doc["curve"] == reference["curve"], "results.json curves differ"
    got = [s["gauss"]["P"] for s in doc["steps"]]
    want = [s["gauss"]["P"] for s in reference["steps"]]
    assert len(got) == len(want) >= 2
    for k, (a, b) in enumerate(zip(got, want)):
        assert a == b, f"Gauss-point P differ at step {k + 1}"


def assert_steps_complete(events: list[dict], n_steps: int) -> None:
    """Every committed step 1..n has a step event; a redone step (resume) only repeats a step."""
    steps = [e["data"]["step"] for e in events if e.get("event") == "step"]
    assert sorted(set(steps)) == list(range(1, n_steps + 1)), steps
