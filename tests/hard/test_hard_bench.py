"""``femdem bench hard`` plumbing: every case is registered and one case writes its JSON."""
import json

from femdem_studies.bench.hard import CASE_FUNCTIONS, _cases, run_hard_bench

from criteria import CRITERIA
from hard_helpers import checks


def test_every_case_is_registered_and_has_criteria():
    assert set(CASE_FUNCTIONS) == set(_cases()) == set(CRITERIA)


def test_run_hard_bench_writes_the_case_json(tmp_path):
    from femdem_protocol.progress import command_progress

    with command_progress("femdem bench hard", 1) as bar:  # what `femdem bench hard` wraps it in
        out = run_hard_bench(True, tmp_path, only=["avalanche-rve"])
    assert bar.done == 1
    assert set(out["wall_s"]) == {"avalanche-rve"}
    doc = json.loads((tmp_path / "hard-avalanche-rve.json").read_text())
    assert doc["quick"] is True and doc["command"] == "femdem bench hard --quick"
    assert "passed" not in doc and "checks" not in doc  # the bench records; the criteria are the tests'
    assert doc["observed"] and all(checks(doc).values()) and doc["margins"]["n_bonds"] == 72
