"""Store key names."""
import pytest

from femdem_protocol import keys as K
from femdem_protocol.status import JobStatus, RunState


def test_snapshot_key_format_and_parse():
    key = K.snapshot_key("run1", 7, 3, K.trial_tag(2, "p1"))
    assert key == "femdem:run1:gp:7:step:3:it2.p1"
    assert K.parse_snapshot_key(key) == ("run1", 7, 3, "it2.p1")
    assert K.attempt_key(key, 0) == key and K.attempt_key(key, 2) == key + ".a2"
    assert K.committed_key("run1") == "femdem:run1:committed"


@pytest.mark.parametrize("bad", ["", "a:b", "a b", "x" * 200])
def test_bad_run_ids_refused(bad):
    with pytest.raises(ValueError):
        K.snapshot_key(bad, 0, 0, "base")


def test_status_enums_are_str():
    assert JobStatus.DONE == "done" and f"{RunState.RUNNING}" == "running"
