"""Snapshot round trip (bit-exact, no pickle) and bitwise determinism across processes."""
import dataclasses
import hashlib
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from femdem_rve.job import run_increment, run_job
from femdem_rve.snapshot import MAGIC, decode, encode
from femdem_rve.state import ARRAY_FIELDS, SCALAR_FIELDS


def _assert_same(a, b):
    for name in ARRAY_FIELDS + ("bonded", "mr"):
        x, y = getattr(a, name), getattr(b, name)
        if x is None or y is None:
            assert x is None and y is None, name
            continue
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), name
    for name in SCALAR_FIELDS:
        assert getattr(a, name) == getattr(b, name), name


@pytest.mark.parametrize("compress", [False, True])
def test_round_trip_bit_exact(packed, compress):
    blob = encode(packed, compress=compress)
    assert blob[:4] == MAGIC and b"pickle" not in blob[:64]
    back = decode(blob)
    _assert_same(packed, back)
    assert encode(back, compress=compress) == blob


def test_round_trip_with_optional_arrays(packed, params_elastic):
    p = dataclasses.replace(params_elastic, bonds=True, moments=True, rolling_beta=0.5,
                            rolling_eta=0.2, fixed_steps=20)
    st = packed.copy()
    st.bonded = (st.fn > 0).astype(np.uint8)
    st.mr = np.zeros(st.m)
    new, _ = run_increment(st, np.diag([-1e-4, 0.0]), p, mode="fixed")
    back = decode(encode(new))
    _assert_same(new, back)
    plain = decode(encode(packed))
    assert plain.bonded is None and plain.mr is None       # absent arrays stay absent


def test_bad_magic_and_version_refused(packed):
    blob = bytearray(encode(packed))
    with pytest.raises(ValueError, match="magic"):
        decode(b"XXXX" + bytes(blob[4:]))
    blob[4] = 99
    with pytest.raises(ValueError, match="version"):
        decode(bytes(blob))


def test_continuation_is_bit_exact(packed, params_elastic):
    # two increments in memory == one increment, snapshot, decode, second increment
    p = dataclasses.replace(params_elastic, fixed_steps=150)
    d = np.array([[-2e-4, 1e-4], [0.0, 1e-4]])
    a, _ = run_increment(packed, d, p)
    a2, r2 = run_increment(a, d, p)
    b = decode(encode(a))
    b2, q2 = run_increment(b, d, p)
    assert r2.P.tobytes() == q2.P.tobytes()
    assert encode(a2) == encode(b2)


_SCRIPT = textwrap.dedent("""
    import hashlib, sys, dataclasses
    import numpy as np
    from femdem_rve.job import run_job
    from femdem_rve.params import DemParams
    blob = open(sys.argv[1], "rb").read()
    p = DemParams(kn=1e7, ks_kn=0.5, friction_deg=30.0, dt_safety=0.3, tol_unbalanced=1e-3,
                  tol_stress=1e-5, strain_per_step=2e-5)
    P, snap, info = run_job(blob, np.array([[-3e-4, 1e-4], [5e-5, 2e-4]]), p)
    print(hashlib.sha256(P.tobytes() + snap).hexdigest(), info["steps"])
""")


def test_determinism_across_processes(packed, params_elastic, tmp_path):
    f = tmp_path / "snap.bin"
    f.write_bytes(encode(packed))
    script = tmp_path / "run.py"
    script.write_text(_SCRIPT)
    outs = [subprocess.run([sys.executable, str(script), str(f)], capture_output=True,
                           text=True, check=True).stdout.strip() for _ in range(2)]
    P, snap, info = run_job(f.read_bytes(), np.array([[-3e-4, 1e-4], [5e-5, 2e-4]]),
                            params_elastic)
    here = hashlib.sha256(P.tobytes() + snap).hexdigest()
    assert outs[0] == outs[1]
    assert outs[0].split()[0] == here


def test_golden_bytes_of_format_v1():
    # pins the v1 layout (magic, header, array order, dtypes); update only with a version bump
    from femdem_rve.packing import make_state
    from femdem_rve.params import DemParams
    st = make_state(np.array([1e-3, 1.5e-3, 1.2e-3]),
                    np.array([[0.1, 0.2], [0.15, 0.2], [0.7, 0.9]]),
                    np.array([[0.05, 0.01], [0.0, 0.04]]), DemParams(kn=1e6))
    st.params_digest = "golden"
    blob = encode(st, compress=False)
    assert blob[:8] == b"FDRV" + (1).to_bytes(2, "little") + (0).to_bytes(2, "little")
    assert hashlib.sha256(blob).hexdigest() == GOLDEN_V1


GOLDEN_V1 = "008454ee9ce3ca4af78284fa0e4d8bc2e8ad3e646970826e37a03e628826fea6"
