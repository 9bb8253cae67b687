"""Hostile input over REST (issue 20 items 5 and 6): no 500, no file outside the allowed folders.

Every refusal must name the field (``loc``) and never the server's folders; a scene may name only
files uploaded with ``PUT /v1/files/{name}`` or kept in the operator's ``input_dir``, and a run
reads its own copy of them.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from api_test_executor import SlowExecutor
from api_test_helpers import wait_for_state

FINISHED = {"completed", "stopped", "failed", "cancelled"}
PACKING = b"# femdem packing v1\n# cell: 0.01 0 0 0.01\nx,y,r\n0.002,0.002,0.001\n0.006,0.006,0.001\n"


def with_packing(scene: dict, name: str) -> dict:
    return {**scene, "material": {"preparation": {"packing_file": name}}}


def with_mesh(scene: dict, name: str) -> dict:
    return {**scene, "macro": {**scene["macro"], "mesh": {"type": "file", "path": name}}}


def assert_no_server_paths(response, *folders: Path) -> None:
    for folder in folders:
        assert str(folder) not in response.text, response.text


def field_error(response, loc: str) -> str:
    assert response.status_code == 422, response.text
    detail = response.json()["detail"]
    messages = [e["msg"] for e in detail if e["loc"] == loc]
    assert messages, detail
    return messages[0]


# --- item 6: no 500 from any query, header or body ----------------------------------------------

def test_huge_integers_in_queries_and_headers_are_422(client, plate_scene) -> None:
    run_id = client.post("/v1/runs", json=plate_scene).json()["id"]
    wait_for_state(client, run_id, FINISHED)
    assert field_error(client.get("/v1/runs?offset=99999999999999999999"), "query.offset")
    assert client.get(f"/v1/runs?offset={2**63 - 1}").json()["data"] == []
    assert field_error(client.get(f"/v1/runs/{run_id}/events?after={2**63}"), "query.after")
    assert field_error(client.get(f"/v1/runs/{run_id}/events", headers={"Last-Event-ID": "9" * 20}),
                       "header.last-event-id")
    # '²' passes str.isdigit; sent as its Latin-1 byte, as a raw HTTP client can
    assert field_error(client.get(f"/v1/runs/{run_id}/events", headers={"Last-Event-ID": "²".encode("latin-1")}),
                       "header.last-event-id")
    assert field_error(client.get(f"/v1/runs/{run_id}/fields/{2**63}"), "path.step")
    # 19 digits beyond the last event (and beyond 2^63 - 1): the stream of a finished run is empty
    r = client.get(f"/v1/runs/{run_id}/events", headers={"Last-Event-ID": "9" * 19})
    assert r.status_code == 200 and "id:" not in r.text


@pytest.mark.parametrize("content_type,body", [
    ("application/json", "[" * 50_000 + "]" * 50_000),
    ("application/json", '{"a":' * 10_000 + "1" + "}" * 10_000),
    ("application/toml", "a = " + "[" * 10_000 + "]" * 10_000),
    ("application/toml", "a = " + "{b = " * 2_000 + "1" + "}" * 2_000),
    ("application/json", '{"kind": "dem", "seed": ' + "9" * 5000 + "}"),
    ("application/toml", 'kind = "dem"\nseed = ' + "9" * 5000),
])
def test_deep_or_huge_bodies_are_422(client, content_type, body) -> None:
    r = client.post("/v1/runs", content=body, headers={"content-type": content_type})
    msg = field_error(r, "body")
    assert "nested deeper" in msg or "too many digits" in msg


def test_a_body_over_the_limit_is_413(make_client, plate_scene) -> None:
    client = make_client(max_request_bytes=2000)
    r = client.post("/v1/runs", content=json.dumps({**plate_scene, "description": "x" * 3000}),
                    headers={"content-type": "application/json"})
    assert r.status_code == 413 and "2000" in r.json()["detail"]


def test_values_must_have_the_schema_types(client, plate_scene) -> None:
    scene = json.loads(json.dumps(plate_scene))
    scene["macro"]["mesh"]["nx"] = "4"
    assert field_error(client.post("/v1/runs", json=scene), "macro.mesh.nx")
    scene["macro"]["mesh"]["nx"] = True
    assert field_error(client.post("/v1/runs", json=scene), "macro.mesh.nx")
    assert field_error(client.post("/v1/runs", json={**plate_scene, "solver": {"preset": {}}}), "solver.preset")


def test_405_lists_every_method_of_the_path(client) -> None:
    r = client.options("/v1/runs")
    assert r.status_code == 405
    assert set(r.headers["allow"].split(", ")) == {"GET", "HEAD", "POST"}
    r = client.patch("/v1/files/x.csv")
    assert set(r.headers["allow"].split(", ")) == {"GET", "HEAD", "PUT", "DELETE"}


def test_openapi_declares_what_the_api_answers(client) -> None:
    doc = client.get("/openapi.json").json()
    text = json.dumps(doc)
    schemas = doc["components"]["schemas"]
    for ref in {part.split('"')[0] for part in text.split('"$ref": "#/components/schemas/')[1:]}:
        assert ref in schemas, f"dangling $ref {ref}"
    assert "HTTPValidationError" not in schemas
    body = doc["paths"]["/v1/runs"]["post"]["requestBody"]["content"]["application/json"]["schema"]
    assert body == {"$ref": "#/components/schemas/Scene"} and "oneOf" in schemas["Scene"]
    for path, item in doc["paths"].items():
        for method, op in item.items():
            if "422" in op["responses"]:
                ref = op["responses"]["422"]["content"]["application/json"]["schema"]["$ref"]
                assert ref.endswith("/FieldErrorsPublic"), (path, method)
            if "{run_id}" in path:
                assert "404" in op["responses"], (path, method)


# --- item 5: files named by a scene ---------------------------------------------------------------

def test_absolute_dotdot_and_unknown_names_are_refused_alike(make_client, plate_scene, tmp_path) -> None:
    data = tmp_path / "data"
    client = make_client(data_dir=data)
    (data / "secret.csv").write_bytes(PACKING)  # exists, next to the database, outside the upload area
    outside = {}
    for name in ("/etc/passwd", "/dev/zero", "../secret.csv", "files/../../secret.csv", "./x.csv", "a//b.csv",
                 ".hidden.csv", "C:\\x.csv", "secret.csv", "no-such-file.csv", "runs.sqlite3"):
        for field, scene in (("material.preparation.packing_file", with_packing(plate_scene, name)),
                             ("macro.mesh.path", with_mesh(plate_scene, name))):
            r = client.post("/v1/runs", json=scene)
            outside[name] = field_error(r, field).replace(repr(name), "NAME")
            assert_no_server_paths(r, tmp_path)
            assert "root:" not in r.text
    # a file that exists outside the folders reads exactly like one that exists nowhere
    assert outside["secret.csv"] == outside["no-such-file.csv"] == outside["runs.sqlite3"]
    assert "absolute" in outside["/etc/passwd"] and "absolute" in outside["/dev/zero"]
    assert "'..'" in outside["../secret.csv"]
    assert client.get("/v1/runs").json()["count"] == 0  # nothing was created


def test_links_out_of_the_folders_fifos_and_big_files_are_refused(make_client, plate_scene, tmp_path) -> None:
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    (tmp_path / "secret.csv").write_bytes(PACKING)
    os.symlink(tmp_path / "secret.csv", inputs / "link.csv")
    os.symlink("/etc/passwd", inputs / "passwd.csv")
    os.mkfifo(inputs / "pipe.csv")
    (inputs / "big.csv").write_bytes(b"#" * 5000)
    (inputs / "sub").mkdir()
    (inputs / "sub" / "ok.csv").write_bytes(PACKING)
    client = make_client(input_dir=inputs, max_input_file_bytes=4096)
    field = "material.preparation.packing_file"
    not_found = field_error(client.post("/v1/runs", json=with_packing(plate_scene, "nothing.csv")), field)
    for name in ("link.csv", "passwd.csv"):
        r = client.post("/v1/runs", json=with_packing(plate_scene, name))
        assert field_error(r, field) == not_found.replace("nothing.csv", name)
    assert "regular file" in field_error(client.post("/v1/runs", json=with_packing(plate_scene, "pipe.csv")), field)
    r = client.post("/v1/runs", json=with_packing(plate_scene, "big.csv"))
    assert "5000 bytes; the limit is 4096" in field_error(r, field)
    assert_no_server_paths(r, tmp_path)
    assert client.post("/v1/runs", json=with_packing(plate_scene, "sub/ok.csv")).status_code == 202


def test_uploads_limits_and_names(make_client) -> None:
    client = make_client(max_input_file_bytes=1000, max_upload_total_bytes=2500)
    r = client.put("/v1/files/p1.csv", content=PACKING)
    assert r.status_code == 201 and r.json()["size"] == len(PACKING)
    assert client.put("/v1/files/p1.csv", content=PACKING).status_code == 200  # replaced
    assert client.put("/v1/files/big.csv", content=b"x" * 1001).status_code == 413
    assert field_error(client.put("/v1/files/empty.csv", content=b""), "body")
    for bad in (".hidden", "a%20b", "..", "x" * 129):
        assert client.put(f"/v1/files/{bad}", content=PACKING).status_code in (404, 405, 422), bad
    assert client.put("/v1/files/two.csv", content=b"y" * 900).status_code == 201
    assert client.put("/v1/files/three.csv", content=b"z" * 900).status_code == 201
    r = client.put("/v1/files/four.csv", content=b"w" * 900)
    assert r.status_code == 507, r.text  # 2500 bytes in all
    listing = client.get("/v1/files").json()
    assert listing["count"] == 3 and listing["total_bytes"] <= 2500
    assert sorted(os.listdir(Path(client.app.state.uploads.folder))) == ["p1.csv", "three.csv", "two.csv"]
    assert client.delete("/v1/files/two.csv").status_code == 204
    assert client.get("/v1/files/two.csv").status_code == 404
    assert client.delete("/v1/files/two.csv").status_code == 404


def test_a_run_reads_its_own_copy_of_an_upload(make_client, plate_scene) -> None:
    executor = SlowExecutor(steps=3, delay_s=0.01)
    client = make_client(executor)
    client.put("/v1/files/start.csv", content=PACKING)
    run = client.post("/v1/runs", json=with_packing(plate_scene, "start.csv")).json()
    client.put("/v1/files/start.csv", content=PACKING.replace(b"0.002,0.002", b"0.003,0.003"))  # replaced later
    client.delete("/v1/files/start.csv")
    assert wait_for_state(client, run["id"], FINISHED)["state"] == "completed"
    given = Path(executor.calls[0]["scene"].material.preparation.packing_file)
    assert given.read_bytes() == PACKING
    assert given.is_relative_to(executor.calls[0]["out_dir"] / "inputs")


def _plate_mesh_file(path: Path) -> None:
    """The plate's 4 x 8 Q8 mesh as Gmsh 2.2 with its four faces as physical line groups."""
    import meshio
    from femdem_macro.fe import rectangle

    src = rectangle(0.05, 0.1, 4, 8, "quad8")
    faces = ("left", "right", "bottom", "top")
    cells = [("quad8", src.cells)] + [("line3", src.edge_sets[f]) for f in faces]
    tags = [np.full(src.n_elements, 1)] + [np.full(src.edge_sets[f].shape[0], 2 + i) for i, f in enumerate(faces)]
    field_data = {"plate": np.array([1, 2])} | {f: np.array([2 + i, 1]) for i, f in enumerate(faces)}
    mesh = meshio.Mesh(np.column_stack([src.points, np.zeros(src.n_nodes)]), cells,
                       cell_data={"gmsh:physical": tags, "gmsh:geometrical": tags}, field_data=field_data)
    meshio.write(str(path), mesh, file_format="gmsh22", binary=False)


@pytest.mark.timeout(300)
def test_an_uploaded_mesh_runs_like_the_generated_one(make_client, plate_scene, tmp_path) -> None:
    """The real executor on the plate: its mesh uploaded as a Gmsh file gives the generated mesh's curve."""
    from femdem_macro.api.deps import default_executor

    client = make_client(default_executor, workers=0, broker_url="")
    _plate_mesh_file(tmp_path / "plate.msh")
    assert client.put("/v1/files/plate.msh", content=(tmp_path / "plate.msh").read_bytes()).status_code == 201
    scene = {**plate_scene, "output": {"figures": False, "vtk": False}}
    generated = client.post("/v1/runs", json=scene).json()["id"]
    uploaded = client.post("/v1/runs", json=with_mesh(scene, "plate.msh")).json()["id"]
    for run_id in (generated, uploaded):
        run = wait_for_state(client, run_id, FINISHED, timeout_s=240)
        assert run["state"] == "completed", run
    a = client.get(f"/v1/runs/{generated}/curve").json()["points"]
    b = client.get(f"/v1/runs/{uploaded}/curve").json()["points"]
    assert len(a) == len(b) >= 2
    q_a = np.array([p["deviatoric_stress"] for p in a])
    q_b = np.array([p["deviatoric_stress"] for p in b])
    assert np.max(np.abs(q_a - q_b)) <= 1e-9 * np.max(np.abs(q_a))  # same mesh, other node numbering


def test_file_contents_are_read_at_submission(make_client, plate_scene, tmp_path) -> None:
    """A packing that is not one, a mesh meshio cannot read (it sys.exit()s) or one without the faces the
    scene names: 422 naming the field, without the server's paths or the file's text."""
    client = make_client()
    client.put("/v1/files/junk.msh", content=b"root:x:0:0:root:/root:/bin/bash\n")
    client.put("/v1/files/junk.csv", content=b"root:x:0:0:root:/root:/bin/bash\n")
    _plate_mesh_file(tmp_path / "plate.msh")
    client.put("/v1/files/plate.msh", content=(tmp_path / "plate.msh").read_bytes())
    r = client.post("/v1/runs", json=with_mesh(plate_scene, "junk.msh"))
    assert "not a mesh file" in field_error(r, "macro.mesh.path")
    r2 = client.post("/v1/runs", json=with_packing(plate_scene, "junk.csv"))
    assert "line 1" in field_error(r2, "material.preparation.packing_file")
    scene = with_mesh(plate_scene, "plate.msh")
    scene["macro"]["displacements"] = [*scene["macro"]["displacements"], {"face": "rim", "ux": 0.0}]
    r3 = client.post("/v1/runs", json=scene)
    assert "no face 'rim'" in field_error(r3, "macro.displacements.3.face")
    for response in (r, r2, r3):
        assert_no_server_paths(response, tmp_path)
        assert "root:" not in response.text
    assert client.get("/v1/runs").json()["count"] == 0


def test_a_library_sys_exit_fails_the_run_not_the_run_thread(make_client, plate_scene) -> None:
    """meshio sys.exit()s on a file it cannot read; SystemExit in an executor must not end the run thread."""
    def exits(scene, out_dir, **kwargs):
        raise SystemExit(1)

    client = make_client(exits)
    run = wait_for_state(client, client.post("/v1/runs", json=plate_scene).json()["id"], FINISHED)
    assert run["state"] == "failed" and run["summary"]["failure"] == {"type": "SystemExit", "retryable": False}
    assert client.get("/readyz").status_code == 200
    client.app.state.run_manager.executor = SlowExecutor(steps=2, delay_s=0.01)
    again = wait_for_state(client, client.post("/v1/runs", json=plate_scene).json()["id"], FINISHED)
    assert again["state"] == "completed"
