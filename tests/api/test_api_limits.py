"""Resource limits over REST (issue 20, item 4): a scene over a limit or a run whose estimated
memory does not fit this deployment is refused with 422 naming the field; nothing is queued."""

from __future__ import annotations

import tomllib

from api_test_helpers import ROOT
from femdem_protocol.scene import SceneLimits

DEMO = tomllib.loads((ROOT / "scenes" / "demo-two-scale.toml").read_text())


def _demo(**material) -> dict:
    scene = tomllib.loads((ROOT / "scenes" / "demo-two-scale.toml").read_text())
    scene["material"].update(material)
    return scene


def test_absurd_mesh_is_refused_before_anything_is_built(client) -> None:
    scene = _demo()
    scene["macro"]["mesh"]["nx"] = 10**9
    r = client.post("/v1/runs", json=scene)
    assert r.status_code == 422
    assert [d["loc"] for d in r.json()["detail"]] == ["macro.mesh.nx"]
    assert "must be at most 2000" in r.json()["detail"][0]["msg"]
    assert client.get("/v1/runs").json()["count"] == 0


def test_a_run_over_the_memory_limit_is_refused_naming_the_field(make_client) -> None:
    client = make_client(limits=SceneLimits(max_run_memory_bytes=64 * 2**20))
    ok = client.post("/v1/runs", json=_demo(n_grains=100))      # ~4 MiB: accepted
    assert ok.status_code == 202, ok.text
    r = client.post("/v1/runs", json=_demo(n_grains=20_000))    # ~850 MiB: refused
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert detail[0]["loc"] == "material.n_grains"
    assert "MiB" in detail[0]["msg"] and "max_run_memory_bytes" in detail[0]["msg"]
    assert client.get("/v1/runs").json()["count"] == 1


def test_the_deployment_raises_the_scene_limits(make_client) -> None:
    scene = _demo(n_grains=60_000)
    assert make_client().post("/v1/runs", json=scene).status_code == 422
    raised = make_client(limits=SceneLimits(max_grains=100_000))
    assert raised.post("/v1/runs", json=scene).status_code == 202
