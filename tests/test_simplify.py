"""Controller simplification keeps crossover behaviour and reports every change."""

import control
import numpy as np
import pytest

from lpv_hinf.synthesis.simplify import crossover_frequency, simplify_controller


def test_far_poles_cancellations_and_integrator():
    # PI-lead-like core, plus a far pole, a near pole-zero pair and a slow pole
    core = control.tf([2.0, 10.0], [1.0, 0.01]) * control.tf([1, 50], [1, 200])
    K = core * control.tf([1], [1 / 1e5, 1]) * control.tf([1, 7.0], [1, 7.05])
    G = control.tf([100.0], [1.0, 1.0])
    wc = crossover_frequency(control.series(K, G))
    rep = simplify_controller(K, crossover=wc, cancel_tol=0.02, integrator=True)
    assert any(abs(p + 1e5) < 1 for p in rep.removed_poles)
    assert len(rep.cancelled_pairs) == 1
    assert rep.snapped_to_integrator and abs(rep.snapped_to_integrator[0] + 0.01) < 1e-9
    Ks = rep.controller
    assert np.min(np.abs(Ks.poles())) < 1e-12
    assert abs(Ks(1j * wc)) == pytest.approx(abs(K(1j * wc)), rel=1e-9)
    assert rep.order_after == rep.order_before - 2  # far pole removed, one pair cancelled


def test_properness_is_kept():
    K = control.tf([1, 2, 3, 4], [1, 5, 6, 7]) * control.tf([1, 1e4], [1, 2e4])
    rep = simplify_controller(K, crossover=10.0, far_factor=20.0, integrator=False)
    assert len(rep.controller.zeros()) <= len(rep.controller.poles())


def test_slow_dipole_is_cancelled_only_when_asked_and_its_creep_goes():
    # a type-1 plant (position loop) and a lead controller with a 6 % gap slow dipole
    # about 8x below crossover (pole -0.6114, zero -0.5775: the position controller of
    # grid point (8, 3) of grids/paper_axis.toml before this rule existed)
    G = control.tf([1.0], [1.0, 0.0]) * control.tf([1.0], [0.05, 1.0])
    dip = control.tf([1.0, 0.5775], [1.0, 0.6114])
    K = 5.0 * control.tf([1.0, 2.0], [1.0, 20.0]) * 10.0 * dip
    wc = crossover_frequency(control.series(K, G))
    assert 20.0 < wc < 30.0
    kept = simplify_controller(K, crossover=wc, cancel_tol=0.02, integrator=False)
    assert kept.cancelled_pairs == []  # 6 % > cancel_tol: the default keeps it
    rep = simplify_controller(K, crossover=wc, cancel_tol=0.02, slow_cancel_tol=0.25, integrator=False)
    ((p, z),) = rep.cancelled_pairs
    assert p == pytest.approx(-0.6114) and z == pytest.approx(-0.5775)
    # crossover behaviour unchanged (gain restored, phase moves by < 0.1 degree)
    assert abs(rep.controller(1j * wc)) == pytest.approx(abs(K(1j * wc)), rel=1e-9)
    dphase = np.angle(rep.controller(1j * wc) / K(1j * wc), deg=True)
    assert abs(dphase) < 0.1
    # the dipole's creep (time constant 1 / 0.58 s) is what is left of the step error after 5 s
    creep = []
    for Kx in (K, rep.controller):
        t = np.linspace(0.0, 30.0, 30001)
        _, y = control.step_response(control.feedback(control.series(Kx, G), 1), t)
        creep.append(float(np.max(np.abs(np.squeeze(y)[t > 5.0] - 1.0))))
    assert creep[0] > 4.0 * creep[1]  # measured 8.4e-4 vs 1.5e-4
    # a fast pair with the same 4 % gap is not touched (only pairs below slow_factor * wc)
    K_fast = 5.0 * control.tf([1.0, 2.0], [1.0, 20.0]) * control.tf([1.0, 57.75], [1.0, 61.14])
    rep_fast = simplify_controller(
        K_fast, crossover=wc, cancel_tol=0.02, slow_cancel_tol=0.25, integrator=False
    )
    assert rep_fast.cancelled_pairs == []


def test_far_zeros_can_be_kept_for_a_schedule():
    # a zero beyond half Nyquist: removed by default, kept (with its gain) for schedules
    K = (
        control.tf([1.0 / 5000.0, 1.0], [1.0])
        * control.tf([1.0, 2.0], [1.0, 20.0])
        * control.tf([1], [1, 100])
    )
    removed = simplify_controller(K, crossover=10.0, integrator=False, max_frequency=3000.0)
    assert any(abs(z + 5000.0) < 1e-6 for z in removed.removed_zeros)
    kept = simplify_controller(
        K, crossover=10.0, integrator=False, max_frequency=3000.0, remove_far_zeros=False
    )
    assert kept.removed_zeros == []
    assert np.min(np.abs(kept.controller.zeros() + 5000.0)) < 1e-6
    w = np.logspace(-1, 4, 50)
    np.testing.assert_allclose(kept.controller(1j * w), K(1j * w), rtol=1e-9)
