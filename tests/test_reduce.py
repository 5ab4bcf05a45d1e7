"""Controller simplification keeps crossover behaviour and reports every change."""

import control
import numpy as np
import pytest

from lpv_hinf.synthesis.reduce import crossover_frequency, simplify_controller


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
