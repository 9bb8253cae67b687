"""Effect switches: off == on with neutral parameters, and one specialisation per set."""
import dataclasses

import numpy as np
import pytest

from femdem_rve.integrate import run_loop
from femdem_rve.kernel_bundles import CellLaw, CellState, Contacts
from femdem_rve.job import run_increment

NEUTRAL = {
    # bonds on but no bond present (flags 0): the Coulomb law is the plain one
    "bonds": dict(bonds=True, cohesion_Pa=1e6, tensile_Pa=1e6),
    # rolling spring of zero stiffness and zero limit: M == 0
    "moments": dict(moments=True, rolling_beta=0.0, rolling_eta=0.0),
    # dashpot with zeta = 0
    "viscous": dict(viscous=True, viscous_zeta=0.0),
    # Cundall damping with alpha = 0
    "local_damping": dict(local_damping=True, local_alpha=0.0),
}


@pytest.mark.parametrize("effect", sorted(NEUTRAL))
def test_effect_off_equals_neutral_on(packed, params_elastic, effect):
    base = dataclasses.replace(params_elastic, viscous=False, fixed_steps=300)
    on = dataclasses.replace(base, **NEUTRAL[effect])
    st = packed.copy()
    if effect == "bonds":
        st.bonded = np.zeros(st.m, np.uint8)
    d = np.array([[-3e-4, 2e-4], [0.0, 1e-4]])
    a, ra = run_increment(st, d, base)
    b, rb = run_increment(st, d, on)
    rel = np.max(np.abs(ra.P - rb.P)) / np.max(np.abs(ra.P))
    assert rel <= 1e-12
    assert np.max(np.abs(a.s - b.s)) <= 1e-12
    assert (a.bonded is None) and (a.mr is None)            # off: arrays absent


def test_effect_sets_compile_to_separate_specialisations(packed, params_elastic):
    run_increment(packed, np.zeros((2, 2)), dataclasses.replace(params_elastic, fixed_steps=2))
    run_increment(packed, np.zeros((2, 2)),
                  dataclasses.replace(params_elastic, fixed_steps=2, viscous=False))
    run_increment(packed, np.zeros((2, 2)),
                  dataclasses.replace(params_elastic, fixed_steps=2, bonds=True, moments=True,
                                      local_damping=True, local_alpha=0.1))
    # run_loop's bundles: Contacts.bonded, Contacts.mr, CellLaw.zeta, CellLaw.alpha are NoneType when the
    # effect is off, so each effect set is its own compiled specialisation with the branches pruned
    def effects(sig):
        contacts, law = sig[1].types, sig[2].types
        return tuple(str(t) for t in (contacts[5], contacts[6], law[9], law[10]))
    sigs = [effects(sig) for sig in run_loop.signatures]
    assert ("none", "none", "float64", "none") in sigs      # viscous only
    assert ("none", "none", "none", "none") in sigs         # plain friction
    full = [s for s in sigs if all(t != "none" for t in s)]
    plain = [s for s in sigs if all(t == "none" for t in s)]
    assert full and plain


def test_pruned_variant_has_no_effect_code():
    # compile two fresh (uncached) variants of the force kernel: with every effect off the
    # machine code must be smaller (no dead bond / rolling / dashpot branches)
    from numba import njit
    from femdem_rve.contact_law import contact_forces
    k = njit(nogil=True)(contact_forces.py_func)
    s = np.array([[0.5, 0.5], [0.51, 0.5]]); z2 = np.zeros((2, 2)); r = np.full(2, 0.6e-3)
    pi = np.array([0], np.int32); pj = np.array([1], np.int32); img = np.zeros((1, 2), np.int32)
    fs = np.zeros(1); fn = np.zeros(1); f = np.zeros((2, 2)); tq = np.zeros(2); out = np.zeros(8)
    cell = CellState(s, z2, np.zeros(2), np.zeros(2), r, np.ones(2), np.ones(2), f, tq, s.copy(), np.eye(2) * 0.1,
                     np.eye(2) * 0.1)
    k(cell, Contacts(pi, pj, img, fs, fn, None, None), 1,
      CellLaw(1e6, 1.0, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, None, None), z2, 1e-6, out, True)
    k(cell, Contacts(pi, pj, img, fs, fn, np.ones(1, np.uint8), np.zeros(1)), 1,
      CellLaw(1e6, 1.0, 0.5, 0.5, 1.0, 1.0, 0.1, 0.0, 0.1, 1.0, None), z2, 1e-6, out, True)
    plain, full = k.signatures
    assert str(plain[1].types[5]) == "none" and str(full[1].types[5]) != "none"
    a_plain, a_full = k.inspect_asm(plain), k.inspect_asm(full)
    assert len(a_plain) < 0.9 * len(a_full)
    # the dashpot's sqrt(m_eff kn) is gone from the pruned variant
    assert a_plain.count("sqrtsd") < a_full.count("sqrtsd")
