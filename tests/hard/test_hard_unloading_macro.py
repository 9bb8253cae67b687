"""Case 3, two-scale: load to 1 %, unload to 0.5 %, reload to 1.5 % axial strain (smooth biaxial test).

Reduced size (100-disc RVEs of 2-8 mm, one Q8 element); the full size (2 x 2 Q8, 400 discs) is
``femdem bench hard``."""
import numpy as np
from femdem_macro.hard.unloading_macro import (
    DRIFT,
    STIFFER,
    STRAINS,
    case_unloading_macro,
    program_points,
    unloading_scene_dict,
)
from hard_helpers import assert_checks


def test_program_points_follow_the_strain_path():
    pts = np.array(program_points())
    top = max(STRAINS)
    # t is the accumulated strain path in %: |Δfactor| · top · 100 = Δt on every segment
    assert np.allclose(np.abs(np.diff(pts[:, 1])) * top * 100, np.diff(pts[:, 0]))
    assert np.allclose(pts[1:, 1] * top, STRAINS)


def test_stepper_lands_on_the_kinks_with_an_incommensurate_step():
    """The scene's steps of 0.2 % land on the kinks anyway; 0.3 % would not: the stepper must cut
    the step at each kink (the program's breakpoints) rather than step across it."""
    from femdem_macro.fe.stepping import StopReport, load_steps
    from femdem_macro.fe.system import DiscreteSystem
    from femdem_macro.scene_problem import (
        build_conditions,
        build_mesh,
        stepping_settings,
    )
    from femdem_protocol.scene import parse_scene

    d = unloading_scene_dict(True)
    t_end = program_points()[-1][0]
    d["solver"]["macro"]["initial_increment"] = d["solver"]["macro"]["max_increment"] = 0.3 / t_end
    scene = parse_scene(d, source="test")
    mesh = build_mesh(scene)
    bcs, loads = build_conditions(scene, mesh)
    system = DiscreteSystem(mesh, bcs, loads, 2, 1.0)

    class Ok:
        converged, iterations, reason, residuals = True, 1, "", []

    gen = load_steps(stepping_settings(scene), system.partition.breakpoints())
    ends = []
    try:
        t_old, t_new = next(gen)
        while True:
            assert t_new - t_old <= 0.3 + 1e-12
            ends.append(t_new)
            t_old, t_new = gen.send(Ok())
    except StopIteration as stop:
        assert isinstance(stop.value, StopReport) and stop.value.completed
    for t_kink, _ in program_points()[1:]:
        assert np.min(np.abs(np.array(ends) - t_kink)) < 1e-12, (t_kink, ends)


def test_unloading_macro_reduced():
    res = case_unloading_macro(quick=True)
    assert_checks(res)
    m = res["margins"]
    # measured (reduced): loading 10.7 MPa, unloading branch 20.0 MPa (ratio 1.87), drift -2.8 %
    assert m["ratio_branch"] > STIFFER and abs(m["drift"]) < DRIFT
    assert abs(m["strain_at_reversal"] - STRAINS[0]) < 1e-9 and abs(m["strain_end_of_unloading"] - STRAINS[1]) < 1e-9
    # the unloading branch is a stress decrease, the reloading branch goes past the reversal q
    assert m["q_end_of_unloading_Pa"] < m["q_at_reversal_Pa"] < m["final_q_Pa"]
    assert m["newton_iterations_at_reversal"]["after"] is not None
