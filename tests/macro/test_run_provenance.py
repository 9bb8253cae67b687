"""What a run records about its floating-point environment (``femdem_macro.run_record.floating_point``)
and how studies write their results (``write_study_json``).

A chaotic DEM turns a last-bit difference into another packing (docs/validation.md, "This host's numbers
differ"); glibc picks its exp/sin/cos/pow implementation by the CPU (an FMA variant where the CPU has
FMA), so the record holds a fingerprint of those functions and the environment variables that switch
code paths."""
import json
import math
import os
import platform
import subprocess
import sys

import pytest

from femdem_macro.run_record import floating_point, libm_fingerprint, software_versions, write_study_json

_PRINT = "import json; from femdem_macro.run_record import floating_point; print(json.dumps(floating_point()))"


def _in_child(**env) -> dict:
    p = subprocess.run([sys.executable, "-c", _PRINT], capture_output=True, text=True, timeout=120,
                       env={**os.environ, **env})
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout)


def test_the_versions_hold_the_floating_point_environment():
    fp = software_versions()["floating_point"]
    assert set(fp) >= {"cpu", "fma", "avx2", "avx512f", "libc", "numpy_simd", "libm_fingerprint", "env"}
    assert len(fp["libm_fingerprint"]) == 16 and int(fp["libm_fingerprint"], 16) >= 0
    if sys.platform == "linux" and platform.machine() == "x86_64":
        assert isinstance(fp["fma"], bool) and fp["cpu"]
    # deterministic: another process in the same environment computes the same fingerprint
    assert _in_child()["libm_fingerprint"] == fp["libm_fingerprint"] == libm_fingerprint()


def _has_fma() -> bool:
    fp = floating_point()
    return bool(fp["fma"]) and (fp["libc"] or "").startswith("glibc")


@pytest.mark.skipif(not _has_fma(), reason="needs glibc on a CPU with FMA (its libm then has two variants)")
def test_the_fingerprint_tells_the_libm_variants_apart():
    """With glibc told the CPU has no FMA (GLIBC_TUNABLES) libm's exp/sin/cos/pow give other last bits for
    some arguments; the fingerprint changes and the record names the variable that did it."""
    tun = "glibc.cpu.hwcaps=-FMA"
    child = _in_child(GLIBC_TUNABLES=tun)
    assert child["env"].get("GLIBC_TUNABLES") == tun
    assert child["libm_fingerprint"] != libm_fingerprint()
    # the difference is real: the child's exp differs in the last bit somewhere on the grid
    code = "import math; print(' '.join(float.hex(math.exp(0.1 + 0.0137 * i)) for i in range(4000)))"
    run = [sys.executable, "-c", code]
    plain = subprocess.run(run, capture_output=True, text=True, timeout=60).stdout.split()
    nofma = subprocess.run(run, capture_output=True, text=True, timeout=60,
                           env={**os.environ, "GLIBC_TUNABLES": tun}).stdout.split()
    diff = [(a, b) for a, b in zip(plain, nofma) if a != b]
    assert len(plain) == len(nofma) == 4000 and diff
    # and by one unit in the last place at most (both variants are within an ulp of the exact value)
    assert all(abs(float.fromhex(a) - float.fromhex(b)) <= math.ulp(float.fromhex(a)) for a, b in diff)


def test_write_study_json_adds_versions_allows_nan_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "study.json"
    doc = {"peak": float("nan"), "n": 3}
    assert write_study_json(path, doc) == path
    back = json.loads(path.read_text())
    assert math.isnan(back["peak"]) and back["n"] == 3
    assert back["versions"]["floating_point"]["libm_fingerprint"] == libm_fingerprint()
    assert [p.name for p in tmp_path.iterdir()] == ["study.json"]
    # versions already in the document are kept (a study re-written as it goes records them once)
    write_study_json(path, {"versions": {"kept": True}})
    assert json.loads(path.read_text())["versions"] == {"kept": True}
    # a value JSON cannot hold: an error before anything is written, the old file intact
    with pytest.raises(TypeError):
        write_study_json(path, {"bad": object()})
    assert json.loads(path.read_text())["versions"] == {"kept": True}
