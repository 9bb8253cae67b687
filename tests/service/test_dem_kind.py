"""The ``dem`` job kind against the real DEM engine, and the service as the RVE material's backend."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from femdem_macro.service import BrokerClient, LocalPool, ServiceRveBackend
from femdem_protocol.broker import Broker, BrokerConfig
from femdem_protocol import keys as K
from femdem_protocol.messages import Job
from femdem_protocol.store import open_store
from femdem_rve.worker import kinds


def _tiny_rve():
    from femdem_rve.packing import make_state
    from femdem_rve.params import DemParams
    from femdem_rve.snapshot import encode

    p = DemParams(kn=1e6, E=1.0, max_steps=10, fixed_steps=5)
    r = np.array([1e-3, 1e-3, 1.2e-3])
    s = np.array([[0.2, 0.2], [0.2 + 2.0e-3 / 0.02, 0.2], [0.6, 0.6]])
    return p, encode(make_state(r, s, np.eye(2) * 0.02, p))


@pytest.fixture
def dem_api(monkeypatch):
    """The real run_job; params_from_dict from the DEM package, or ``DemParams(**d)`` until it exists."""
    pytest.importorskip("femdem_rve.job")
    from femdem_rve.job import run_job
    from femdem_rve.params import DemParams

    try:
        kinds._dem_api()
    except kinds.JobKindUnavailable:
        monkeypatch.setattr(kinds, "_dem_api", lambda: (run_job, lambda d: DemParams(**d)))


def test_dem_kind_runs_the_engine_and_writes_the_trial(dem_api, tmp_path):
    params, snapshot = _tiny_rve()
    store = open_store(f"local:{tmp_path / 's'}")
    store.put(K.snapshot_key("r", 0, 0, "init"), snapshot)
    job = Job(id="j", kind="dem", run="r", gp=0, step=1, snapshot_key=K.snapshot_key("r", 0, 0, "init"),
              trial_key=K.snapshot_key("r", 0, 1, "it0.base"), dF=np.eye(2) * 1e-6,
              params={**dataclasses.asdict(params), "_mode": "fixed"})
    res = kinds.run_dem(job, kinds.JobContext(store=store, worker="t"))
    assert res.P.shape == (2, 2) and np.isfinite(res.P).all()
    assert res.trial_key == job.trial_key and store.exists(res.trial_key)
    assert res.info["store_s"] >= 0 and res.info["dem_s"] > 0
    from femdem_rve.snapshot import decode

    decode(store.get(res.trial_key))  # a valid snapshot
    perturbed = dataclasses.replace(job, id="p", trial_key=None)
    assert kinds.run_dem(perturbed, kinds.JobContext(store=store)).trial_key is None
    garbage = dataclasses.replace(job, id="g", snapshot_key="femdem:r:gp:0:step:0:bad")
    store.put(garbage.snapshot_key, b"\x00" * 64)
    with pytest.raises(Exception):
        kinds.run_dem(garbage, kinds.JobContext(store=store))


def test_service_backend_runs_requests_and_commits(tmp_path):
    from femdem_macro.materials.rve import RveRequest

    url = f"local:{tmp_path / 's'}"
    store = open_store(url)
    for g in range(3):
        store.put(K.snapshot_key("run", g, 0, "init"), b"rve-%d" % g)
    with Broker(config=BrokerConfig(heartbeat_s=0.2)) as broker, \
            LocalPool(2, broker.backend_url, url, worker_args=["--no-warmup", "--heartbeat-s", "0.2"]):
        broker.wait_for_workers(2)
        with BrokerClient(broker.frontend_url) as client:
            backend = ServiceRveBackend(client, store, "run", params={}, kind="noop")
            reqs = [RveRequest(g, K.snapshot_key("run", g, 0, "init"), np.eye(2) * g,
                               K.snapshot_key("run", g, 1, "it0.base")) for g in range(3)]
            reqs += [RveRequest(g, K.snapshot_key("run", g, 0, "init"), np.eye(2), None) for g in range(3)]
            replies = backend.run(reqs)
            assert [r.P[0, 0] for r in replies] == [0, 1, 2, 1, 1, 1]
            assert [r.out_key for r in replies[3:]] == [None] * 3
            store.put(K.snapshot_key("run", 0, 1, "it1.base"), b"older iteration")
            backend.commit(1, {g: r.out_key for g, r in enumerate(replies[:3])})
    c = store.get_committed("run")
    assert c.step == 1 and store.get(c.pointers[2]) == b"rve-2"
    assert not store.exists(K.snapshot_key("run", 0, 1, "it1.base"))  # trials collected


def test_service_backend_reproduces_the_in_process_backend_bit_for_bit(tmp_path):
    pytest.importorskip("femdem_rve.from_scene")
    from pathlib import Path

    from femdem_macro.materials.rve import RveRequest
    from femdem_macro.rve_backends import InProcessBackend
    from femdem_macro.service import ServiceBackend
    from femdem_protocol.scene.loader import load_scene
    from femdem_rve.from_scene import params_from_scene, prepare_from_scene
    from femdem_rve.snapshot import encode

    scene = load_scene(Path(__file__).parents[2] / "scenes" / "demo-two-scale.toml")
    state, _ = prepare_from_scene(scene)
    params = params_from_scene(scene)
    dF = np.array([[-1e-4, 2e-5], [2e-5, 5e-5]])

    def requests(tag):
        reqs = [RveRequest(g, K.snapshot_key("r", g, 0, "init"), dF * (g + 1),
                           K.snapshot_key("r", g, 1, tag)) for g in range(2)]
        return reqs + [RveRequest(g, K.snapshot_key("r", g, 0, "init"), dF + 2e-5 * np.eye(2), None)
                       for g in range(2)]

    replies = {}
    for name in ("local", "service"):
        url = f"local:{tmp_path / name}"
        store = open_store(url)
        for g in range(2):
            store.put(K.snapshot_key("r", g, 0, "init"), encode(state))
        if name == "local":
            backend = InProcessBackend(store, params, "r")
        else:
            backend = ServiceBackend(store, url, params, "r", workers=2,
                                     worker_args=("--no-warmup", "--heartbeat-s", "0.5"))
        try:
            replies[name] = backend.run(requests("it0.base"))
            backend.commit(1, {g: r.out_key for g, r in enumerate(replies[name][:2])})
            assert store.get_committed("r").step == 1
            replies[name + "_snap"] = [store.get(r.out_key) for r in replies[name][:2]]
        finally:
            backend.close()
    for a, b in zip(replies["local"], replies["service"]):
        assert np.array_equal(a.P, b.P) and a.out_key == b.out_key and a.converged == b.converged
    assert replies["local_snap"] == replies["service_snap"]


def test_dem_kind_result_carries_bond_counts_over_the_wire(dem_api, tmp_path):
    """A periodic chain of two bonded discs (1.9 mm apart, radii 1 mm, cell 3.8 mm wide) stretched
    20 %: both bonds break in tension. The Result's info map (optional keys, protocol 1.0 unchanged)
    carries bonds_initial = 2 and bonds_intact = 0 through encode/decode; no keys without bonds."""
    from femdem_protocol.wire import decode, encode
    from femdem_rve.packing import make_state
    from femdem_rve.params import DemParams
    from femdem_rve.snapshot import encode as encode_rve

    p = DemParams(kn=1e6, E=1.0, max_steps=10, fixed_steps=5, substeps=50, bonds=True, cohesion_Pa=1.0,
                  tensile_Pa=1.0)
    st = make_state(np.array([1e-3, 1e-3]), np.array([[0.25, 0.5], [0.75, 0.5]]), np.diag([3.8e-3, 0.02]), p)
    assert st.m == 2  # the direct pair and the pair across the periodic boundary
    st.bonded = np.ones(st.m, np.uint8)
    store = open_store(f"local:{tmp_path / 's'}")
    key = K.snapshot_key("r", 0, 0, "init")
    store.put(key, encode_rve(st))
    job = Job(id="b", kind="dem", run="r", gp=0, step=1, snapshot_key=key, dF=np.diag([0.2, 0.0]),
              params={**dataclasses.asdict(p), "_mode": "fixed"})
    res = decode(encode(kinds.run_dem(job, kinds.JobContext(store=store, worker="t"))))
    assert (res.info["bonds_initial"], res.info["bonds_intact"], res.info["broken_bonds"]) == (2, 0, 2)
    store.put(K.snapshot_key("r", 1, 0, "init"), _tiny_rve()[1])
    plain_job = dataclasses.replace(job, id="n", snapshot_key=K.snapshot_key("r", 1, 0, "init"),
                                    params={**dataclasses.asdict(_tiny_rve()[0]), "_mode": "fixed"})
    assert "bonds_initial" not in kinds.run_dem(plain_job, kinds.JobContext(store=store)).info


def _demo_rve():
    from pathlib import Path

    from femdem_protocol.scene.loader import load_scene
    from femdem_rve.from_scene import params_from_scene, params_to_dict, prepare_from_scene
    from femdem_rve.snapshot import encode

    scene = load_scene(Path(__file__).parents[2] / "scenes" / "demo-two-scale.toml")
    state, _ = prepare_from_scene(scene)
    params = params_from_scene(scene)
    return params, params_to_dict(params), encode(state)


def test_dem_gp_job_gives_the_separate_dem_jobs_results_bit_for_bit(tmp_path):
    """One ``dem-gp`` job (base + 4 perturbed runs) against the 5 ``dem`` jobs the RVE material
    would otherwise send: the same P (bitwise), the same trial snapshot bytes, per-run info."""
    pytest.importorskip("femdem_rve.from_scene")
    _, pdict, snapshot = _demo_rve()
    dF = np.array([[-1e-4, 2e-5], [2e-5, 5e-5]])
    stack = np.array([dF] + [dF + 2e-5 * (np.arange(4) == m).reshape(2, 2) for m in range(4)])
    init = K.snapshot_key("r", 0, 0, "init")
    results = {}
    for name in ("gp", "separate"):
        store = open_store(f"local:{tmp_path / name}")
        store.put(init, snapshot)
        ctx = kinds.JobContext(store=store, worker="t")
        trial = K.snapshot_key("r", 0, 1, "it0.base")
        if name == "gp":
            res = kinds.run_dem_gp(Job(id="g", kind="dem-gp", run="r", gp=0, step=1, snapshot_key=init,
                                       trial_key=trial, params=dict(pdict), dF=stack), ctx)
            assert res.P.shape == (5, 2, 2) and len(res.info["runs"]) == 4
            assert all(r["steps"] > 0 and "converged" in r for r in res.info["runs"])
            results[name] = (res.P, store.get(res.trial_key))
        else:
            base = kinds.run_dem(Job(id="b", kind="dem", run="r", gp=0, step=1, snapshot_key=init,
                                     trial_key=trial, params=dict(pdict), dF=stack[0]), ctx)
            Ps = [base.P] + [kinds.run_dem(Job(id=f"p{m}", kind="dem", run="r", gp=0, step=1, snapshot_key=init,
                                               params={**pdict, "_substeps_like": stack[0].ravel().tolist()},
                                               dF=stack[m]), ctx).P for m in range(1, 5)]
            results[name] = (np.array(Ps), store.get(base.trial_key))
        store.close()
    assert np.array_equal(results["gp"][0], results["separate"][0])
    assert results["gp"][1] == results["separate"][1]
    assert not np.array_equal(results["gp"][0][0], results["gp"][0][1])  # the perturbation did something


@pytest.mark.parametrize("shape", [(2, 2), (0, 2, 2), (10, 2, 2), (3, 3, 3)])
def test_dem_gp_job_refuses_a_bad_dF_stack_naming_the_field(tmp_path, shape):
    store = open_store(f"local:{tmp_path / 's'}")
    job = Job(id="x", kind="dem-gp", snapshot_key="femdem:r:gp:0:step:0:init", dF=np.zeros(shape))
    with pytest.raises(ValueError, match=r"dem-gp job x: field 'dF' must be a \(k, 2, 2\) array"):
        kinds.run_dem_gp(job, kinds.JobContext(store=store))


def _req(gp, in_key, dF, out_key=None, like=None):
    from femdem_macro.materials.rve import RveRequest

    return RveRequest(gp, in_key, np.asarray(dF, dtype=float), out_key,
                      substeps_like=None if like is None else np.asarray(like, dtype=float))


def test_group_requests_joins_each_base_with_its_own_perturbed_runs():
    from femdem_macro.service.rve_backend import group_requests

    d0, d1 = np.eye(2) * 1e-4, np.eye(2) * 2e-4
    reqs = [_req(0, "k0", d0, "t0"), _req(1, "k1", d1, "t1"),
            _req(0, "k0", d0 + 1e-9, like=d0), _req(1, "k1", d1 + 1e-9, like=d1),
            _req(0, "k0", d0 - 1e-9, like=d0), _req(1, "k1", d1 - 1e-9, like=d1),
            _req(1, "k1", d1, like=d0),           # names another base's ΔF: stays alone
            _req(0, "other", d0, like=d0),        # another input snapshot: alone
            _req(2, "k2", d0)]                    # a run that stores nothing and perturbs nothing
    assert group_requests(reqs, None) == [[0, 2, 4], [1, 3, 5], [6], [7], [8]]
    assert group_requests(reqs, 1) == [[0, 2, 4], [1, 3, 5], [6], [7], [8]]  # 2 points >= 2 x 1 worker
    assert group_requests(reqs, 2) == [[i] for i in range(len(reqs))]  # 2 points < 2 x 2 workers
    many = [_req(0, "k", d0, "t")] + [_req(0, "k", d0 + 1e-9 * (m + 1), like=d0) for m in range(12)]
    groups = group_requests(many, None)
    assert groups[0] == list(range(9)) and groups[1:] == [[i] for i in range(9, 13)]  # at most 9 runs
    assert sorted(i for g in groups for i in g) == list(range(13))


def test_service_backend_with_dem_gp_jobs_reproduces_the_in_process_backend_bit_for_bit(tmp_path):
    """The RVE material's requests (base + 4 perturbed per point, as ``RveMaterial.evaluate`` forms
    them) through 1 worker, grouped into ``dem-gp`` jobs, against the in-process backend."""
    pytest.importorskip("femdem_rve.from_scene")
    from femdem_macro.rve_backends import InProcessBackend
    from femdem_macro.service import ServiceBackend
    from femdem_macro.service.rve_backend import group_requests

    from femdem_macro.materials.rve import iteration_requests

    params, _, snapshot = _demo_rve()
    dF = np.array([np.array([[-1e-4, 2e-5], [2e-5, 5e-5]]) * (g + 1) for g in range(3)])
    reqs = iteration_requests([K.snapshot_key("r", g, 0, "init") for g in range(3)], dF,
                              [K.snapshot_key("r", g, 1, "it0.base") for g in range(3)])
    assert len(reqs) == 15 and all(r.substeps_like is not None for r in reqs[3:])
    assert len(group_requests(reqs, 1)) == 3
    replies = {}
    for name in ("local", "service"):
        url = f"local:{tmp_path / name}"
        store = open_store(url)
        for g in range(3):
            store.put(K.snapshot_key("r", g, 0, "init"), snapshot)
        backend = (InProcessBackend(store, params, "r") if name == "local" else
                   ServiceBackend(store, url, params, "r", workers=1,
                                  worker_args=("--no-warmup", "--heartbeat-s", "0.5")))
        try:
            replies[name] = backend.run(reqs)
            if name == "service":
                assert backend._backend.counters["jobs"] == 3  # one dem-gp job per Gauss point
            replies[name + "_snap"] = [store.get(r.out_key) for r in replies[name][:3]]
        finally:
            backend.close()
    for a, b in zip(replies["local"], replies["service"], strict=True):
        assert np.array_equal(a.P, b.P) and a.out_key == b.out_key and a.converged == b.converged
        assert a.info["steps"] == b.info["steps"]
    assert replies["local_snap"] == replies["service_snap"]
