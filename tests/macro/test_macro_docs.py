"""The usage example of docs/macro-fe.md runs (examples are tests)."""
import os
import re

DOC = os.path.join(os.path.dirname(__file__), "..", "..", "docs", "macro-fe.md")


def test_docs_usage_example_runs(tmp_path, monkeypatch, capsys):
    text = open(DOC).read()
    block = re.search(r"## Usage\n\n```python\n(.*?)```", text, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(block, "macro-fe.md", "exec"), ns)
    res = ns["res"]
    assert res.completed and abs(res.curve("eps_axial")[-1] + 0.05) < 1e-12
    assert (tmp_path / "results.json").exists()
    # confinement equilibrium: the symmetry face carries the dead confining load p·H = 1e5 · 0.1 N
    last = res.steps[-1]
    assert abs(last.reactions["right"][0] + 1e4) < 1e-6 * 1e4
    assert abs(last.reactions["left"][0]) < 1e-6 * 1e4  # free in x: f_int = f_ext there
    assert abs(last.P_avg[0, 0] + 1e5) < 1e-6 * 1e5
