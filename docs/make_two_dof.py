"""The two-degree-of-freedom comparison of docs/tutorial.md: ``python docs/make_two_dof.py``.

Designs the shipped paper axis with the four-block feedback and its prefilters
(``lpv-hinf design --example paper --weights four-block``), and draws the H-infinity loop
beside both PI yardsticks, on one figure, under a velocity reference step (link velocity)
and a current load step (motor-velocity error).  Writes docs/figures/two_dof_steps.png and
docs/figures/two_dof_numbers.json (and the prefilter candidates' trade-off,
docs/figures/two_dof_prefilter_front.png); every number the tutorial quotes for this comparison
comes from that file.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
warnings.filterwarnings("ignore")

import control  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lpv_hinf.analysis.baseline import pi_controller, setpoint_prefilter  # noqa: E402
from lpv_hinf.analysis.loops import velocity_loop  # noqa: E402
from lpv_hinf.analysis.metrics import step_response  # noqa: E402
from lpv_hinf.analysis.plots import plot_prefilter_front  # noqa: E402
from lpv_hinf.examples import load_example  # noqa: E402
from lpv_hinf.jsonfile import json_value  # noqa: E402
from lpv_hinf.workflow.design import DesignOptions, design_axis  # noqa: E402

OUT = Path(__file__).parent / "figures"


def _roots(K) -> dict[str, list[list[float]]]:
    """Poles and zeros of a controller as [real, imaginary] pairs."""
    K = control.ss(K)

    def pairs(r):
        return [[float(x.real), float(x.imag)] for x in np.sort_complex(r)]

    return {"poles": pairs(np.linalg.eigvals(np.asarray(K.A))), "zeros": pairs(control.zeros(K))}


def main() -> None:
    af = load_example("paper")
    ax = af.axis
    d = design_axis(ax, options=DesignOptions(weights="four-block", sample_time=af.sample_time))
    ref = d.baseline.velocity
    rob = d.robust_baseline.velocity
    b = rob.setpoint_weight
    loops = {
        "H∞ four-block + prefilter": velocity_loop(ax, d.velocity.continuous, prefilter=d.velocity.prefilter),
        f"reference-tuned PI (kp {ref.kp:.3g}, ki {ref.ki:.3g})": velocity_loop(
            ax, pi_controller(ref.kp, ref.ki)
        ),
        f"robust PI (kp {rob.kp:.3g}, ki {rob.ki:.3g}, b {b:.2f})": velocity_loop(
            ax, pi_controller(rob.kp, rob.ki), prefilter=setpoint_prefilter(rob.ki, b)
        ),
    }
    t_ref = np.linspace(0.0, 0.6, 3001)
    t_load = np.linspace(0.0, 1.5, 3001)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for name, lp in loops.items():
        y = step_response(lp.sys, 0, t_ref)[lp.index("link_velocity")]
        a1.plot(t_ref, y, label=name)
        e = step_response(lp.sys, 1, t_load)[lp.index("motor_velocity")]
        a2.plot(t_load, e, label=name)
    a1.axhspan(0.99, 1.01, color="0.85", label="1 % band")
    a1.set_xlabel("time [s]")
    a1.set_ylabel("link velocity [rad/s] per rad/s of reference")
    a1.set_title("velocity reference step (link)")
    a1.legend(fontsize=8, loc="lower right")
    a2.axhline(0.0, color="0.6", lw=0.8)
    a2.set_xlabel("time [s]")
    a2.set_ylabel("motor velocity [rad/s] per A of load current")
    a2.set_title("load step (1 A at the plant input)")
    a2.legend(fontsize=8, loc="lower right")
    fig.suptitle("Paper axis: the two-degree-of-freedom H∞ loop and both PI yardsticks")
    fig.tight_layout()
    OUT.mkdir(exist_ok=True)
    fig.savefig(OUT / "two_dof_steps.png", dpi=120)
    vm, fb = d.velocity.metrics, d.velocity.metrics["feedback"]
    numbers = {
        "hinf": {
            "feedback_zeta_min": fb.zeta_min,
            "feedback_disk_margin": fb.disk_margin,
            "feedback_noise_gain": fb.noise_gain,
            "load_iae": fb.load_iae,
            "load_recovery_time": fb.load_recovery_time,
            "link_settling_1pct": vm["continuous"].link.settling_time_1pct,
            "link_settling_1pct_discrete": vm["discrete"].link.settling_time_1pct,
            "link_settling_1pct_plus30": vm["continuous_plus30"].link.settling_time_1pct,
            "link_overshoot": vm["continuous"].link.overshoot,
            "link_overshoot_plus30": vm["continuous_plus30"].link.overshoot,
            "current_peak": vm["continuous"].current_peak,
            "prefilter": d.velocity.prefilter_info,
            "controller": _roots(d.velocity.continuous),
            "prefilter_order": int(control.ss(d.velocity.prefilter).nstates),
            "position": d.position.metrics["continuous"].as_dict(),
            "position_plus30": d.position.metrics["continuous_plus30"].as_dict(),
            "position_search": {
                k: d.position.weights.params["search"][k] for k in ("feasible", "violation", "bounds")
            },
        },
        "reference_pi": {"kp": ref.kp, "ki": ref.ki, "metrics": ref.metrics["continuous"].as_dict()},
        "robust_pi": {k: rob.as_dict()[k] for k in ("kp", "ki", "bounds")}
        | {
            "b": b,
            "metrics": rob.metrics["continuous"].as_dict(),
            "setpoint_weighted": rob.weighted_metrics["continuous"].as_dict(),
        },
        "load_iae_ratio_to_robust_pi": fb.load_iae / rob.metrics["continuous"].load_iae,
    }
    (OUT / "two_dof_numbers.json").write_text(json.dumps(json_value(numbers), indent=1, default=float))
    tg = d.velocity.prefilter_info["targets"]
    front = d.velocity.prefilter_info["front"]
    plot_prefilter_front(
        front,
        OUT / "two_dof_prefilter_front.png",
        nominal_target=tg["link_settling_1pct"],
        robust_target=tg["link_settling_1pct_plus30"],
        chosen=front[d.velocity.prefilter_info["front_chosen"]],
        title="Paper axis: velocity prefilter candidates (four-block feedback fixed)",
    )
    print(json.dumps({k: v for k, v in numbers.items() if k != "hinf"}, indent=1, default=float)[:2000])


if __name__ == "__main__":
    main()
