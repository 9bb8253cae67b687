"""Assertions shared by the hard-case tests."""
import json

from criteria import checks

__all__ = ["assert_checks", "checks"]


def assert_checks(res: dict) -> None:
    """Every check of a hard case (:func:`criteria.checks`: its observed facts and its case's criteria)
    must hold; the failure message carries the measured margins."""
    failed = [k for k, v in checks(res).items() if not v]
    assert not failed, f"{res['case']}: failed {failed}; margins: {json.dumps(res['margins'], default=str)[:3000]}"
