"""The macro driver refuses an absurd trial F before any material (RVE) sees it (issue 20, item 2):
non-finite, inverted (det F <= 0) or degenerate (a principal stretch beyond 50 or below 1/50)."""

from __future__ import annotations

import numpy as np
import pytest

from femdem_macro.fe.newton import MAX_STRETCH, _check_F


def _rot(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def test_ordinary_deformations_pass() -> None:
    F = np.stack([np.eye(2), np.diag([0.9, 1.05]), _rot(0.7) @ np.diag([1.3, 0.8]), np.diag([0.05, 10.0])])
    assert _check_F(F) is None


@pytest.mark.parametrize("F, words", [
    (np.diag([1.0, np.nan]), "non-finite"),
    (np.diag([-1.0, 1.0]), "inverted element: det F <= 0"),
    (np.array([[1.0, 2.0], [0.5, 1.0]]), "inverted element: det F <= 0"),          # det 0
    (np.diag([1.0, 1.1 * MAX_STRETCH]), "degenerate element"),
    (_rot(1.0) @ np.diag([0.9 / MAX_STRETCH, 1.0]), "degenerate element"),
    # the Newton iterate of issue 20 was not refused by det F > 0 alone; its stretches are 0.055 and 2.71,
    # within the bounds: the RVE refuses it (its cell would be thinner than a disc)
])
def test_absurd_deformations_are_refused(F, words) -> None:
    msg = _check_F(np.stack([np.eye(2), F]))
    assert msg is not None and words in msg and "at 1 Gauss points" in msg, msg


def test_principal_stretches_are_those_of_F() -> None:
    # a shear that stretches by exactly 60 along a rotated axis is refused, 40 is not
    for lam, refused in ((60.0, True), (40.0, False)):
        F = _rot(0.3) @ np.diag([lam, 1.0]) @ _rot(-1.1)
        assert (_check_F(F[None]) is not None) == refused
