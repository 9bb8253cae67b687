"""The dependency rule on the two-scale path: femdem_macro imports femdem_protocol, never femdem_rve
(the in-process RVE is the entry point ``femdem.rve_engines`` ``dem``, loaded when a run needs it)."""
import subprocess
import sys

from femdem_protocol.rve_engine import ENGINE_GROUP, RveEngine, load_engine

TWO_SCALE_PATH = ["femdem_macro.run_two_scale", "femdem_macro.rve_setup", "femdem_macro.rve_backends",
                  "femdem_macro.write_behind", "femdem_macro.materials", "femdem_macro.materials.rve",
                  "femdem_macro.service", "femdem_macro.service.rve_backend", "femdem_macro.service.embedded",
                  "femdem_macro.service.local_pool"]


def test_the_two_scale_path_imports_no_femdem_rve():
    code = ("import sys\n" + "".join(f"import {m}\n" for m in TWO_SCALE_PATH)
            + "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'femdem_rve')\n"
            + "assert not bad, bad\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]


def test_the_dem_engine_is_found_through_the_entry_point():
    engine = load_engine("dem")
    assert isinstance(engine, RveEngine) and type(engine).__module__ == "femdem_rve.engine_plugin"
    try:
        load_engine("no-such-engine")
    except RuntimeError as exc:
        assert ENGINE_GROUP in str(exc) and "femdem-rve" in str(exc)
    else:
        raise AssertionError("an unknown engine name must raise")
