"""Cohesive RVE (bonds from preparation) under tension; dynamic mode step count."""
import dataclasses
import math

import numpy as np
import pytest

from femdem_rve.engine import time_step
from femdem_rve.job import run_increment
from femdem_rve.packing import prepare_rve


@pytest.fixture(scope="module")
def cohesive(params_elastic):
    p = dataclasses.replace(params_elastic, bonds=True, cohesion_Pa=2e5, tensile_Pa=1e5)
    return prepare_rve(80, 1e-3, 2e-3, "uniform", 0.5, 1e5, 21, p), p


def test_bonds_created_on_final_contacts(cohesive):
    st, p = cohesive
    assert st.bonded is not None and st.bonded.sum() == np.sum(st.fn > 0) > 0


def test_cohesive_rve_carries_tension_then_bonds_break(cohesive):
    st, p = cohesive
    # isotropic stretch of 3e-2 (about 3 p0 / K): a frictional packing loses every contact
    d = np.eye(2) * 3e-2
    _, strong = run_increment(st, d, dataclasses.replace(p, cohesion_Pa=1e12, tensile_Pa=1e12,
                                                         max_steps=20_000))
    assert strong.broken_bonds == 0 and np.trace(strong.sigma) > 0.0      # tension carried
    _, weak = run_increment(st, d, dataclasses.replace(p, max_steps=20_000))
    assert weak.broken_bonds > 0
    assert np.trace(weak.sigma) < np.trace(strong.sigma)


def test_dynamic_mode_runs_at_physical_rate(packed, params_elastic):
    p = dataclasses.replace(params_elastic, dynamic=True, strain_rate=50.0)
    d = np.array([[-1e-3, 0.0], [0.0, 0.0]])
    dt = time_step(packed, p)
    _, r = run_increment(packed, d, p)
    assert r.steps == r.load_steps == math.ceil(1e-3 / (50.0 * dt))
    assert r.converged                                  # no stopping test: always 'fixed'
