"""Mixed strain/stress control of the cell: the servo biaxial test.

The axial rate ``L_yy = axial_strain_rate`` [1/s] is prescribed; ``sigma_xx`` is held
at ``-sigma_lateral`` (a confining pressure, tension positive) and the shear stress at
zero by a servo on ``L_xx`` and the symmetric ``L_xy = L_yx`` (``shear = "stress"``, the
default), or the shear strain at zero (``shear = "strain"``: ``L_xy = L_yx = 0``, the servo on
``L_xx`` only: ``F_new = (I + L dt) F`` with a diagonal ``L``, so a diagonal ``F`` stays
exactly diagonal)::

    L_ab = rate_max clip((sigma_target_ab - sigma_ab) / (servo_frac sigma_ref), -1, 1)

with ``rate_max = servo_rate_factor |axial_strain_rate|`` and the reference stress ``sigma_ref =
sigma_lateral`` for a confining pressure, ``stress_scale`` for any ``sigma_lateral <= 0`` (a free
lateral face, or a lateral tension of a bonded packing).  The servo gain is set from
the physics when ``kappa`` is given (default None: the plain scale
``servo_frac sigma_lateral``): it is replaced by ``rate_max M tau / kappa``, with ``M`` the largest
isotropic modulus of the contact-network tangent of the initial state, ``tau =
sqrt(A) / c`` the wave transit time of the cell, ``c = sqrt(M / rho_bulk)``; i.e. the
servo corrects a stress error ``e`` at the rate ``kappa e / (M tau)``.  Measured on
400 discs (1:4, E = 380 GPa, sigma_lateral = 1 MPa): the plain scale holds sigma_xx
within 1.5 % at 0.5 /s and 4 % at 2 /s (shear stress 0.4 % resp. 17 %: 2 /s is too fast
to be quasi-static there); kappa = 5 gives 3 % / 12 %.  Axial strain is the log
strain ``eps_yy = ln F_yy`` (so ``eps_yy = axial_strain_rate t`` exactly), volumetric
strain ``eps_v = ln det F`` (dilation positive).
"""

from __future__ import annotations

import math

import numpy as np

from femdem_protocol import detmath

from .engine import run_steps, time_step
from .integrate import STOP_FIXED
from .state import RveState
from .tangent import contact_network_tangent

__all__ = ["run_mixed", "servo_modulus_time"]


def servo_modulus_time(state: RveState, params) -> float:
    """``M tau`` [Pa s]: largest isotropic modulus of the affine tangent times the wave
    transit time ``sqrt(A) sqrt(rho_bulk / M)`` of the cell."""
    a = contact_network_tangent(state, params, slip=False)
    s = 0.25 * (a + a.transpose(1, 0, 2, 3) + a.transpose(0, 1, 3, 2) + a.transpose(1, 0, 3, 2))
    k = np.einsum("iikk", s) / 4.0
    g = (np.einsum("ijij", s) - 2.0 * k) / 4.0
    m = max(k, g, 1e-30)
    area = abs(float(detmath.det2(state.h)))
    rho = float(np.sum(state.mass)) / area
    return m * math.sqrt(area) * math.sqrt(rho / m)


def run_mixed(
    state: RveState,
    params,
    axial_strain_rate: float,
    sigma_lateral: float,
    final_strain: float,
    record_every: int = 100,
    *,
    servo_frac: float = 0.05,
    servo_rate_factor: float = 4.0,
    kappa: float | None = None,
    shear: str = "stress",
    stress_scale: float | None = None,
) -> dict:
    """Run a servo-controlled biaxial test in place on ``state`` up to ``final_strain``.

    Parameters
    ----------
    axial_strain_rate : signed [1/s] (negative = axial compression).
    sigma_lateral : lateral stress [Pa], compression positive (target ``sigma_xx = -sigma_lateral``): a
        confining pressure > 0, or 0 or a tension < 0 (then ``stress_scale`` is needed).
    final_strain : signed axial log strain, same sign as the rate.
    record_every : DEM steps between two recorded points.
    kappa : servo gain factor (see module docstring); None uses the plain scale
        ``servo_frac sigma_lateral``.  servo_rate_factor : ``rate_max / |rate|``.
    shear : ``"stress"`` (servo holds ``sigma_xy = 0``) or ``"strain"`` (``L_xy = L_yx = 0``).
    stress_scale : reference stress ``sigma_ref`` [Pa] > 0 of the servo and of ``lateral_error_max`` when
        ``sigma_lateral <= 0`` (e.g. the preparation's p0); unused for a confining pressure.

    Returns
    -------
    dict of (R,) arrays ``step, strain_axial, sigma_axial (sigma_yy), sigma_lateral
    (sigma_xx), sigma_shear`` [Pa], ``volumetric_strain, shear_strain`` (``(F_xy + F_yx) / 2``)
    [-] and ``lateral_error_max``: the largest ``|sigma_xx + sigma_lateral| / sigma_ref``
    after the first 5 % of the curve.
    """
    if axial_strain_rate == 0.0 or final_strain / axial_strain_rate <= 0.0:
        raise ValueError("final_strain and axial_strain_rate must be nonzero, same sign")
    if shear not in ("stress", "strain"):
        raise ValueError(f"shear must be 'stress' or 'strain', got {shear!r}")
    if sigma_lateral > 0.0:
        sigma_ref = sigma_lateral
    elif stress_scale is not None and stress_scale > 0.0:
        sigma_ref = float(stress_scale)
    else:
        raise ValueError(
            f"stress_scale: a lateral stress {sigma_lateral:g} Pa <= 0 needs a reference stress > 0, "
            f"got {stress_scale!r}"
        )
    dt = time_step(state, params)
    eps0 = detmath.log(float(state.F[1, 1]))
    n = int(math.ceil((final_strain - eps0) / (axial_strain_rate * dt)))
    n = max(n, 1)
    l_presc = np.zeros((2, 2))
    l_presc[1, 1] = axial_strain_rate
    mask = np.array([[1.0, 1.0], [1.0, 0.0]]) if shear == "stress" else np.array([[1.0, 0.0], [0.0, 0.0]])
    target = np.array([[-sigma_lateral, 0.0], [0.0, 0.0]])
    rate_max = servo_rate_factor * abs(axial_strain_rate)
    scale = servo_frac * sigma_ref
    if kappa is not None:
        scale = rate_max * servo_modulus_time(state, params) / kappa
    servo = dict(l_presc=l_presc, mask=mask, target=target, scale=scale, rate_max=rate_max, tol=0.0)
    n_rec = n // max(record_every, 1) + 1
    out = run_steps(
        state, params, n_total=n, stop_mode=STOP_FIXED, servo=servo, record_every=record_every, n_records=n_rec, dt=dt
    )
    rec = out["rec"]
    h = rec[:, 1:5].reshape(-1, 2, 2)
    F = detmath.mm2(h, detmath.inv2(state.h0))
    eps_a = np.array([detmath.log(float(v)) for v in F[:, 1, 1]])
    eps_v = np.array([detmath.log(abs(float(v))) for v in detmath.det2(F)])
    sxx = rec[:, 5]
    k0 = max(1, len(sxx) // 20)
    err = float(np.max(np.abs(sxx[k0:] + sigma_lateral)) / sigma_ref) if len(sxx) > k0 else float("nan")
    return dict(
        step=rec[:, 0].astype(np.int64),
        strain_axial=eps_a,
        sigma_axial=rec[:, 8],
        sigma_lateral=sxx,
        sigma_shear=0.5 * (rec[:, 6] + rec[:, 7]),
        volumetric_strain=eps_v,
        shear_strain=0.5 * (F[:, 0, 1] + F[:, 1, 0]),
        lateral_error_max=err,
        steps=out["steps"],
        dt=dt,
    )
