"""Issue 23 point 3 over REST: a submitted scene whose mesh file has the wrong cells, or lacks a face
its conditions name, is refused with 422 naming the field; nothing is created."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# two triangles with line groups bottom, top, left (Gmsh 2.2 ASCII, written by hand)
TRIANGLES = (ROOT / "tests" / "data" / "two-triangles.msh").read_text(encoding="utf-8")


def test_mesh_cells_and_faces_are_checked_on_submit(client, plate_scene) -> None:
    assert client.put("/v1/files/tri.msh", content=TRIANGLES.encode()).status_code == 201
    assert client.put("/v1/files/q8.msh", content=(ROOT / "scenes/data/plate-q8.msh").read_bytes()).status_code == 201
    mesh = {"type": "file", "path": "tri.msh"}
    r = client.post("/v1/runs", json={**plate_scene, "macro": {**plate_scene["macro"], "mesh": mesh}})
    assert r.status_code == 422, r.text
    assert any(e["loc"] == "macro.element" and "triangle" in e["msg"] for e in r.json()["detail"]), r.text
    bcs = [{**bc, "face": "sidee"} if bc["face"] == "right" else bc for bc in plate_scene["macro"]["displacements"]]
    macro = {**plate_scene["macro"], "mesh": {"type": "file", "path": "q8.msh"}, "displacements": bcs}
    r = client.post("/v1/runs", json={**plate_scene, "macro": macro})
    assert r.status_code == 422, r.text
    assert any(e["loc"].startswith("macro.displacements.") and "sidee" in e["msg"] for e in r.json()["detail"]), r.text
    assert client.get("/v1/runs").json()["count"] == 0
