"""The batched frequency response agrees with python-control's per-frequency evaluation."""

import control
import numpy as np

from lpv_hinf.examples import load_example
from lpv_hinf.lti.frequency import freqresp
from lpv_hinf.model.axis import axis_ss


def _reference(sys: control.LTI, w: np.ndarray) -> np.ndarray:
    s = control.ss(sys)
    x = np.exp(1j * w * float(s.dt)) if s.isdtime(strict=True) else 1j * w
    return np.asarray(s(x)).reshape(-1)  # SLICOT TB05AD, one call per frequency


def test_modal_path_matches_python_control():
    G = axis_ss(load_example("paper").axis)[0, 0]  # lightly damped resonance, distinct poles
    w = np.logspace(-2, 4, 500)
    np.testing.assert_allclose(freqresp(G, w), _reference(G, w), rtol=1e-9)


def test_defective_matrix_takes_the_batched_solve_and_matches():
    # a triple pole at -2 (one Jordan block) plus an integrator: eigenvectors are singular
    A = np.array([[-2.0, 1.0, 0.0, 0.0], [0.0, -2.0, 1.0, 0.0], [0.0, 0.0, -2.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    sys = control.ss(A, [[0.0], [0.0], [1.0], [1.0]], [[1.0, 0.5, 0.0, 0.2]], [[0.1]])
    assert np.linalg.cond(np.linalg.eig(A)[1]) > 1e8
    w = np.logspace(-3, 3, 2500)  # more than one block of frequencies
    np.testing.assert_allclose(freqresp(sys, w), _reference(sys, w), rtol=1e-10)


def test_discrete_system_is_evaluated_on_the_unit_circle():
    G = control.c2d(control.ss(control.tf([10.0], [1.0, 2.0, 10.0])), 1e-3)
    w = np.linspace(0.1, 3000.0, 300)
    np.testing.assert_allclose(freqresp(G, w), _reference(G, w), rtol=1e-9)


def test_response_evaluator_paths_agree_with_python_control_mimo():
    # modal path (distinct poles), Schur path (a Jordan block) and the LU path, two inputs, three outputs
    from lpv_hinf.lti.frequency import ResponseEvaluator

    rng = np.random.default_rng(7)
    Aj = np.array(
        [[-2.0, 1.0, 0.0, 0.0], [0.0, -2.0, 1.0, 0.0], [0.0, 0.0, -2.0, 1.0], [0.0, 0.0, 0.0, -0.5]]
    )
    Ar = rng.normal(size=(4, 4)) - 3.0 * np.eye(4)
    B, C, D = rng.normal(size=(4, 2)), rng.normal(size=(3, 4)), rng.normal(size=(3, 2))
    x = 1j * np.logspace(-2, 3, 700)
    for A, modal in ((Ar, True), (Aj, False)):
        sys = control.ss(A, B, C, D)
        ref = np.stack([np.asarray(sys(xk)) for xk in x])  # TB05AD, one call per point
        ev = ResponseEvaluator(A, B, C, D)
        assert ev.modal is modal
        np.testing.assert_allclose(ev(x), ref, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(ev.exact(x), ref, rtol=1e-10, atol=1e-12)
