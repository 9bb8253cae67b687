"""Assertions shared by the hard-case tests."""
import json

__all__ = ["assert_checks"]


def assert_checks(res: dict) -> None:
    """Every check of a hard case must hold; the failure message carries the measured margins."""
    failed = [k for k, v in res["checks"].items() if not v]
    assert not failed, f"{res['case']}: failed {failed}; margins: {json.dumps(res['margins'], default=str)[:3000]}"
