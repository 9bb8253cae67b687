"""The ``dem`` job kind against the real DEM engine, and the service as the RVE material's backend."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from femdem_macro.materials.rve import gauss_point_jobs
from femdem_macro.service import BrokerClient, LocalPool, ServiceBackend
from femdem_macro.service.rve_backend import join_results, split_jobs
from femdem_protocol.broker import Broker, BrokerConfig
from femdem_protocol import keys as K
from femdem_protocol.messages import Job
from femdem_protocol.micro import micro_from_info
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


def test_dem_kind_runs_the_engine_and_writes_the_trial(tmp_path):
    params, snapshot = _tiny_rve()
    store = open_store(f"local:{tmp_path / 's'}")
    store.put(K.snapshot_key("r", 0, 0, "init"), snapshot)
    job = Job(id="j", kind="dem", run="r", gp=0, step=1, snapshot_key=K.snapshot_key("r", 0, 0, "init"),
              trial_key=K.snapshot_key("r", 0, 1, "it0.base"), dF=np.eye(2)[None] * 1e-6,
              params=dataclasses.asdict(params), mode="fixed")
    res = kinds.run_dem(job, kinds.JobContext(store=store, worker="t"))
    assert res.P.shape == (1, 2, 2) and np.isfinite(res.P).all() and res.runs == [] and res.tangent is None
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


def test_service_backend_runs_jobs_and_commits(tmp_path):
    """noop jobs echo dF as P: 3 Gauss points of 2 runs each on 2 workers are split into one-run
    jobs (3 < 2 points per worker) and joined back into one Result per point."""
    url = f"local:{tmp_path / 's'}"
    store = open_store(url)
    for g in range(3):
        store.put(K.init_key("run", g), b"rve-%d" % g)
    jobs = [Job(kind="noop", run="run", gp=g, step=1, snapshot_key=K.init_key("run", g),
                trial_key=K.snapshot_key("run", g, 1, "it0.base"), dF=np.array([np.eye(2) * g, np.eye(2)]))
            for g in range(3)]
    with Broker(config=BrokerConfig(heartbeat_s=0.2)) as broker, \
            LocalPool(2, broker.backend_url, url, worker_args=["--no-warmup", "--heartbeat-s", "0.2"]):
        broker.wait_for_workers(2)
        with BrokerClient(broker.frontend_url) as client:
            backend = ServiceBackend(client, store, "run", n_workers=2)
            results = backend.run(jobs)
            assert backend.counters["jobs"] == 6  # split: one job per run
            assert [r.P.shape for r in results] == [(2, 2, 2)] * 3
            assert [r.P[0, 0, 0] for r in results] == [0, 1, 2] and all(r.P[1, 0, 0] == 1 for r in results)
            assert [len(r.runs) for r in results] == [1, 1, 1]
            assert [r.trial_key for r in results] == [j.trial_key for j in jobs]
            store.put(K.snapshot_key("run", 0, 1, "it1.base"), b"older iteration")
            backend.commit(1, {g: r.trial_key for g, r in enumerate(results)})
    c = store.get_committed("run")
    assert c.step == 1 and store.get(c.pointers[2]) == b"rve-2"
    assert not store.exists(K.snapshot_key("run", 0, 1, "it1.base"))  # trials collected


def test_service_backend_reproduces_the_in_process_backend_bit_for_bit(tmp_path):
    pytest.importorskip("femdem_rve.from_scene")
    from femdem_macro.rve_backends import InProcessBackend

    _, pdict, snapshot = _demo_rve()
    dF = np.array([np.array([[-1e-4, 2e-5], [2e-5, 5e-5]]) * (g + 1) for g in range(2)])
    jobs = gauss_point_jobs([K.init_key("r", g) for g in range(2)], dF, run="r", step=1, params=pdict,
                            scheme="forward", network_tangent=True)
    results = {}
    for name in ("local", "service"):
        url = f"local:{tmp_path / name}"
        store = open_store(url)
        for g in range(2):
            store.put(K.init_key("r", g), snapshot)
        if name == "local":
            backend = InProcessBackend(store, "r")
        else:  # 2 points on 2 workers: split into one-run jobs
            backend = ServiceBackend.embedded(store, url, "r", workers=2,
                                              worker_args=("--no-warmup", "--heartbeat-s", "0.5"))
        try:
            results[name] = backend.run(jobs)
            if name == "service":
                assert backend.counters["jobs"] == 10
            backend.commit(1, {g: r.trial_key for g, r in enumerate(results[name])})
            assert store.get_committed("r").step == 1
            results[name + "_snap"] = [store.get(r.trial_key) for r in results[name]]
        finally:
            backend.close()
    for a, b in zip(results["local"], results["service"], strict=True):
        assert a.P.shape == (5, 2, 2) and np.array_equal(a.P, b.P) and a.trial_key == b.trial_key
        assert np.array_equal(a.tangent, b.tangent)
        assert [d["steps"] for d in (a.info, *a.runs)] == [d["steps"] for d in (b.info, *b.runs)]
        assert [d["converged"] for d in (a.info, *a.runs)] == [d["converged"] for d in (b.info, *b.runs)]
        assert a.info["micro"] == b.info["micro"] and 0.0 < a.info["micro"]["solid_fraction"] < 1.0
    assert results["local_snap"] == results["service_snap"]


def test_dem_kind_result_carries_bond_counts_over_the_wire(tmp_path):
    """A periodic chain of two bonded discs (1.9 mm apart, radii 1 mm, cell 3.8 mm wide) stretched
    20 %: both bonds break in tension. The Result's info map (optional keys)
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
    job = Job(id="b", kind="dem", run="r", gp=0, step=1, snapshot_key=key, dF=np.diag([0.2, 0.0])[None],
              params=dataclasses.asdict(p), mode="fixed")
    res = decode(encode(kinds.run_dem(job, kinds.JobContext(store=store, worker="t"))))
    assert (res.info["bonds_initial"], res.info["bonds_intact"], res.info["broken_bonds"]) == (2, 0, 2)
    assert "micro" not in res.info  # no trial key: no state kept, none described
    kept = dataclasses.replace(job, id="t", trial_key=K.snapshot_key("r", 0, 1, "it0.base"))
    micro = micro_from_info(decode(encode(kinds.run_dem(kept, kinds.JobContext(store=store, worker="t")))).info)
    assert micro["broken_bonds"] == 2 and micro["n_contacts"] == 0  # the micro map survives the wire
    store.put(K.snapshot_key("r", 1, 0, "init"), _tiny_rve()[1])
    plain_job = dataclasses.replace(job, id="n", snapshot_key=K.snapshot_key("r", 1, 0, "init"),
                                    params=dataclasses.asdict(_tiny_rve()[0]))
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


def test_stacked_job_gives_the_separate_one_run_jobs_results_bit_for_bit(tmp_path):
    """One ``dem`` job of 5 runs (base + 4 perturbed) against the 5 one-run jobs the service sends
    when it splits it: the same P (bitwise), the same trial snapshot bytes, per-run info."""
    pytest.importorskip("femdem_rve.from_scene")
    _, pdict, snapshot = _demo_rve()
    dF = np.array([[-1e-4, 2e-5], [2e-5, 5e-5]])
    stack = np.array([dF] + [dF + 2e-5 * (np.arange(4) == m).reshape(2, 2) for m in range(4)])
    init = K.init_key("r", 0)
    job = Job(id="g", kind="dem", run="r", gp=0, step=1, snapshot_key=init, trial_key=K.snapshot_key("r", 0, 1, "t"),
              params=dict(pdict), dF=stack, tangent=True)
    results = {}
    for name in ("stacked", "separate"):
        store = open_store(f"local:{tmp_path / name}")
        store.put(init, snapshot)
        ctx = kinds.JobContext(store=store, worker="t")
        if name == "stacked":
            res = kinds.run_dem(job, ctx)
            assert res.P.shape == (5, 2, 2) and len(res.runs) == 4 and res.tangent.shape == (2, 2, 2, 2)
            assert all(r["steps"] > 0 and "converged" in r for r in res.runs)
        else:
            sent, groups = split_jobs([job], 0)
            assert groups == [[0, 1, 2, 3, 4]] and [j.n_runs for j in sent] == [1] * 5
            assert all(np.array_equal(j.substeps_like, stack[0]) and j.trial_key is None for j in sent[1:])
            res = join_results(job, [kinds.run_dem(j, ctx) for j in sent])
        results[name] = (res, store.get(res.trial_key))
        store.close()
    (a, snap_a), (b, snap_b) = results["stacked"], results["separate"]
    assert np.array_equal(a.P, b.P) and np.array_equal(a.tangent, b.tangent) and snap_a == snap_b
    assert [r["steps"] for r in a.runs] == [r["steps"] for r in b.runs]
    assert not np.array_equal(a.P[0], a.P[1])  # the perturbation did something


@pytest.mark.parametrize("shape", [(2, 2), (0, 2, 2), (10, 2, 2), (3, 3, 3)])
def test_dem_job_refuses_a_bad_dF_stack_naming_the_field(tmp_path, shape):
    store = open_store(f"local:{tmp_path / 's'}")
    job = Job(id="x", kind="dem", snapshot_key="femdem:r:gp:0:step:0:init", dF=np.zeros(shape))
    with pytest.raises(ValueError, match=r"dem job x: field 'dF' must be a \(k, 2, 2\) array"):
        kinds.run_dem(job, kinds.JobContext(store=store))


def test_split_jobs_keeps_a_point_together_with_enough_points_per_worker():
    d0 = np.eye(2) * 1e-4
    jobs = gauss_point_jobs([f"k{g}" for g in range(4)], np.array([d0 * (g + 1) for g in range(4)]), run="r",
                            step=1, params={}, scheme="central")
    assert [j.n_runs for j in jobs] == [9] * 4
    assert split_jobs(jobs, None) == (jobs, [[0], [1], [2], [3]])
    assert split_jobs(jobs, 2)[1] == [[0], [1], [2], [3]]  # 4 points >= 2 x 2 workers
    sent, groups = split_jobs(jobs, 3)  # 4 < 2 x 3: one job per run, the bases first
    assert len(sent) == 36 and [sent[i].gp for i in range(4)] == [0, 1, 2, 3]
    assert groups[1] == [1 + 4 * i for i in range(9)]
    assert all(sent[i].trial_key is not None for i in range(4)) and all(s.trial_key is None for s in sent[4:])
    assert sorted(i for g in groups for i in g) == list(range(36))


def test_gauss_point_jobs_stack_the_forward_perturbations_after_the_base():
    dF = np.array([[[1e-4, 0.0], [0.0, -2e-4]]])
    (job,) = gauss_point_jobs(["femdem:r:gp:0:step:0:init"], dF, run="r", step=3, params={"E": 1.0},
                              scheme="forward", epsilon=1e-5)
    assert job.dF.shape == (5, 2, 2) and np.array_equal(job.dF[0], dF[0])
    for m in range(4):
        assert np.array_equal(job.dF[1 + m], dF[0] + 1e-5 * (np.arange(4) == m).reshape(2, 2))
    assert job.trial_key == K.trial_key("r", 0, 3, K.input_digest("femdem:r:gp:0:step:0:init", dF[0]))
    assert job.kind == "dem" and job.step == 3 and job.params == {"E": 1.0} and not job.tangent
