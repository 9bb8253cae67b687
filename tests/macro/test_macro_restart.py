"""Restart: a run stopped after step k and resumed from its checkpoint gives the same steps, bit for bit."""
from __future__ import annotations

import numpy as np
import pytest

from femdem_macro.fe import Checkpoint, DisplacementBC, Pressure, Problem, Program, SteppingSettings, rectangle, run
from femdem_macro.materials import DamageStVenantKirchhoff, NumericalTangent

from macro_helpers import LAMBDA, MU


class _Stop(Exception):
    pass


def _problem():
    mesh = rectangle(0.05, 0.1, 2, 3, "quad8")
    mat = NumericalTangent(DamageStVenantKirchhoff(LAMBDA, MU, kappa0=2e-3, kappa_f=2e-2), epsilon=1e-7)
    bcs = [DisplacementBC("right", 0, 0.0), DisplacementBC("bottom", 1, 0.0), DisplacementBC("top", 1, -0.004),
           DisplacementBC("top", 0, 0.0)]
    loads = [Pressure("left", 2e3, program=Program((0.0, 1.0), (1.0, 1.0)))]
    return Problem(mesh, mat, bcs, loads, quadrature_order=2, acoustic=True,
                   stepping=SteppingSettings(t_end=1.0, dt=0.07, dt_max=0.2, dt_min=1e-4))


@pytest.mark.parametrize("stop_after", [1, 3])
def test_restart_is_bit_exact(tmp_path, stop_after):
    full = run(_problem())
    assert full.completed and len(full.steps) > stop_after + 1

    ckpt_path = tmp_path / "checkpoint.npz"

    def on_step(rec):
        if rec.step == stop_after + 1:
            raise _Stop

    with pytest.raises(_Stop):
        run(_problem(), on_step=on_step, on_checkpoint=lambda c: c.save(ckpt_path))
    ckpt = Checkpoint.load(ckpt_path)
    assert ckpt.step == stop_after
    rest = run(_problem(), restart=ckpt)
    assert rest.completed
    assert [s.step for s in rest.steps] == [s.step for s in full.steps[stop_after:]]
    for a, b in zip(full.steps[stop_after:], rest.steps):
        assert a.t == b.t
        assert np.array_equal(a.u, b.u)
        assert np.array_equal(a.gauss["P"], b.gauss["P"])
        assert np.array_equal(a.gauss["indicator"], b.gauss["indicator"])
        assert a.newton["residuals"] == b.newton["residuals"]


def test_checkpoint_round_trip_keeps_string_fields(tmp_path):
    from femdem_macro.materials import MaterialState

    st = MaterialState(np.eye(2)[None].repeat(3, 0), {"key": np.array(["a:1", "b:2", "c:3"], dtype=object),
                                                      "kappa": np.array([1.0, 2.0, 3.0])})
    c = Checkpoint(4, 0.5, 0.1, np.arange(6.0), np.zeros((3, 2, 2)), np.ones((3, 2, 2, 2, 2)), st, {"det_q_min": np.ones(3)})
    c.save(tmp_path / "c.npz")
    d = Checkpoint.load(tmp_path / "c.npz")
    assert d.step == 4 and d.t == 0.5 and d.dt == 0.1
    assert list(d.state.fields["key"]) == ["a:1", "b:2", "c:3"]
    assert np.array_equal(d.state.fields["kappa"], st.fields["kappa"])
    assert np.array_equal(d.A, c.A) and np.array_equal(d.reference["det_q_min"], np.ones(3))
