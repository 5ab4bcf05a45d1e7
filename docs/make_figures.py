"""Regenerate the figures and numbers of docs/tutorial.md: ``python docs/make_figures.py``.

Writes docs/figures/tutorial_*.png and docs/figures/tutorial_numbers.json (every number
the tutorial quotes comes from this file).
"""

from __future__ import annotations

import dataclasses
import json
import os
import warnings
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
warnings.filterwarnings("ignore")

import control  # noqa: E402

from lpv_hinf.analysis.loops import velocity_loop  # noqa: E402
from lpv_hinf.analysis.plots import plot_responses, plot_tradeoff, plot_weights  # noqa: E402
from lpv_hinf.examples import load_example  # noqa: E402
from lpv_hinf.model.axis import axis_ss  # noqa: E402
from lpv_hinf.synthesis.weights import paper_zero_preserving_choices  # noqa: E402
from lpv_hinf.workflow.design import DesignOptions, design_axis, design_velocity  # noqa: E402
from lpv_hinf.workflow.tuning import tradeoff  # noqa: E402

OUT = Path(__file__).parent / "figures"


def summary(m):
    if not m.stable:
        return {"stable": False, "zeta_min": m.zeta_min}
    return {
        "motor_overshoot": m.motor.overshoot,
        "link_overshoot": m.link.overshoot,
        "link_settling": m.link.settling_time,
        "link_settling_1pct": m.link.settling_time_1pct,
        "slowest_time_constant": m.slowest_time_constant,
        "zeta_min": m.zeta_min,
        "zeta_min_frequency": m.zeta_min_frequency,
        "load_iae": m.load_iae,
        "load_rings": m.load_rings,
        "load_recovery_time": m.load_recovery_time,
        "load_iae_10s": m.load_iae_10s,
        "noise_gain": m.noise_gain,
        "disk_margin": m.disk_margin,
        "sensitivity_peak": m.sensitivity_peak,
    }


def main() -> None:
    OUT.mkdir(exist_ok=True)
    ax = load_example("paper").axis
    ax30 = ax.with_(link_inertia=1.3 * ax.link_inertia)
    numbers: dict = {}
    std = design_velocity(ax, options=DesignOptions(weights="standard", baseline=False))
    paper = design_velocity(ax, options=DesignOptions(zero_preserving=paper_zero_preserving_choices()))
    full = design_axis(ax, options=DesignOptions())
    ours = full.velocity
    pi = full.baseline.velocity.controller
    rpi = full.robust_baseline.velocity
    for name, d in (("standard", std), ("paper_zero_preserving", paper), ("zero_preserving", ours)):
        numbers[name] = {k: summary(v) for k, v in d.metrics.items()}
        numbers[name]["gamma_opt"] = d.synthesis.gamma_opt
        numbers[name]["gamma"] = d.synthesis.gamma
    numbers["pi"] = {k: m.as_dict() for k, m in full.baseline.velocity.metrics.items()}
    numbers["pi"]["kp"] = full.baseline.velocity.kp
    numbers["pi"]["ki"] = full.baseline.velocity.ki
    numbers["robust_pi"] = full.robust_baseline.velocity.as_dict()
    numbers["position"] = {k: summary(v) for k, v in full.position.metrics.items()}

    def curves(a, *designs):
        return [
            (lab, velocity_loop(a, d[1], prefilter=d[3] if len(d) > 3 else None), {"color": d[2]})
            for d in designs
            for lab in (d[0],)
        ]

    b = full.robust_baseline.velocity.setpoint_weight
    sets = {
        "standard": [("standard H-inf", std.continuous, "C3")],
        "paper": [("zero-preserving (paper)", paper.continuous, "C1")],
        "ours": [
            ("H-inf: zero-preserving + disturbance channel", ours.continuous, "C0"),
            ("reference-tuned PI", pi, "C7"),
            ("robust PI", rpi.controller, "C1"),
            (f"robust PI, setpoint weight b = {b:.2f}", rpi.controller, "C2", rpi.setpoint_prefilter),
        ],
    }
    for key, ds in sets.items():
        panels = [("nominal link inertia", curves(ax, *ds)), ("+30 % link inertia", curves(ax30, *ds))]
        plot_responses(panels, OUT / f"tutorial_{key}_step.png", outputs=("motor_velocity", "link_velocity"),
                       t_end=2.0 if key == "standard" else 1.0, ylabel="velocity [rad/s] (link x Kr)",
                       title=f"velocity step: {ds[0][0]}")
        plot_responses(panels, OUT / f"tutorial_{key}_load.png", outputs=("motor_velocity", "link_velocity"),
                       input_index=1, t_end=2.0, ylabel="velocity deviation [rad/s]",
                       title=f"unit current step at the plant input: {ds[0][0]}", reference=None)
    G = control.tf(axis_ss(ax)[0, 0])
    for key, d in (("standard", std), ("ours", ours)):
        plot_weights(G, d.continuous, d.weights.WS, d.weights.WT, OUT / f"tutorial_{key}_weights.png",
                     title=f"{key}: |S|, |T| against the weights", S_target=d.weights.S_target,
                     T_target=d.weights.T_target)
    rows = tradeoff(ax, field="disturbance_gain", values=[0.05, 0.1, 0.2, 0.3, 0.44, 0.6, 0.8, 1.2, 1.8])
    numbers["tradeoff_disturbance_gain"] = rows
    plot_tradeoff(rows, "disturbance_gain", OUT / "tutorial_tradeoff.png",
                  pi_iae=numbers["pi"]["continuous"]["load_iae"],
                  title="the disturbance-channel gain trades load rejection against the reference step")
    rows2 = tradeoff(ax, field="dipole_zero_ratio", values=[0.08, 0.12, 0.169, 0.25, 0.35, 0.5])
    numbers["tradeoff_dipole_zero_ratio"] = rows2
    plot_tradeoff(rows2, "dipole_zero_ratio", OUT / "tutorial_tradeoff_dipole.png",
                  pi_iae=numbers["pi"]["continuous"]["load_iae"], title="the dipole of T*")
    (OUT / "tutorial_numbers.json").write_text(json.dumps(numbers, indent=1, default=float))
    print(json.dumps({k: numbers[k]["continuous"] if "continuous" in numbers[k] else None
                      for k in ("standard", "paper_zero_preserving", "zero_preserving", "pi")}, indent=1,
                     default=float))


if __name__ == "__main__":
    _ = dataclasses
    main()
