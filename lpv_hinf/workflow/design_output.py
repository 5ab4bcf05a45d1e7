"""Writing one axis design to disk: ``design.json``, figures and a text summary."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import control

from ..analysis.loops import position_loop, velocity_loop
from ..analysis.plots import (
    continuous_style,
    discrete_style,
    plot_bode,
    plot_prefilter_front,
    plot_responses,
    plot_weights,
)
from ..jsonfile import write_json
from ..model.axis import axis_ss
from .design import ROBUSTNESS_INERTIA_FACTOR, AxisDesign, position_plant_tf

__all__ = [
    "ControllerSet",
    "controller_sets",
    "write_design",
    "write_design_figures",
    "summary_text",
]


def write_design(d: AxisDesign, out: Path) -> dict[str, Path]:
    """Write ``design.json`` and the figures of a design into ``out``; returns the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    paths["json"] = write_json(out / "design.json", d.to_json())
    paths.update(write_design_figures(d, out))
    (out / "summary.txt").write_text(summary_text(d) + "\n", encoding="utf-8")
    paths["summary"] = out / "summary.txt"
    return paths


@dataclass(frozen=True)
class ControllerSet:
    """The two controllers of one cascade drawn in the design figures.

    ``discrete`` controllers are drawn (thin dashed, same colour) when given.
    ``label`` names the set in the velocity-loop figures, ``position_label`` (default
    ``label``) in the position-loop figures.  A new yardstick in the figures is one
    more entry of :func:`controller_sets`.
    """

    label: str
    velocity: control.LTI
    position: control.LTI | None
    color: str
    velocity_discrete: control.LTI | None = None
    position_discrete: control.LTI | None = None
    position_label: str | None = None
    velocity_prefilter: control.LTI | None = None
    velocity_prefilter_discrete: control.LTI | None = None

    def name(self, loop: str) -> str:
        """The label of the set in figures of ``loop`` ("velocity" or "position")."""
        return (self.position_label or self.label) if loop == "position" else self.label


def controller_sets(d: AxisDesign) -> list[ControllerSet]:
    """The H-infinity cascade (continuous and delivered discrete) and the PI yardsticks of a design.

    The reference-tuned PI (with its P position loop), its setpoint-weighted form when
    the tuned weight differs from 1, and the robust PI plain and setpoint-weighted
    (velocity figures only: no position controller is tuned around it).
    """
    v, p = d.velocity, d.position
    sets = [ControllerSet("H-inf", v.continuous, p.continuous, "C0", v.discrete, p.discrete)]
    if d.baseline is not None:
        base = d.baseline.velocity
        sets.append(
            ControllerSet(
                "PI (reference-tuned)",
                base.controller,
                None if d.baseline.position is None else d.baseline.position.controller,
                "C3",
                position_label="P around the reference-tuned PI",
            )
        )
        b = base.setpoint_weight
        if b < 0.999:
            sets.append(
                ControllerSet(
                    f"PI (reference-tuned), setpoint weight b={b:.2f}",
                    base.controller,
                    None,
                    "C5",
                    velocity_prefilter=base.setpoint_prefilter,
                )
            )
    if d.robust_baseline is not None:
        rb = d.robust_baseline.velocity
        b = rb.setpoint_weight
        sets.append(ControllerSet("robust PI", rb.controller, None, "C1"))
        sets.append(
            ControllerSet(
                f"robust PI, setpoint weight b={b:.2f}",
                rb.controller,
                None,
                "C2",
                velocity_prefilter=rb.setpoint_prefilter,
            )
        )
    return sets


def _curves(sets: list[ControllerSet], build, Ts: float, loop: str) -> list:
    """(label, loop, style) for every set: continuous solid, discrete thin dashed."""
    out = []
    for cs in sets:
        if loop == "position" and cs.position is None:
            continue
        name = cs.name(loop)
        out.append(
            (
                f"{name} continuous",
                build(cs.velocity, cs.position, None, cs.velocity_prefilter),
                continuous_style(cs.color),
            )
        )
        if cs.velocity_discrete is not None and cs.position_discrete is not None:
            out.append(
                (
                    f"{name} discrete (Ts {Ts * 1e3:.3g} ms)",
                    build(cs.velocity_discrete, cs.position_discrete, Ts, cs.velocity_prefilter_discrete),
                    discrete_style(cs.color),
                )
            )
    return out


def write_design_figures(d: AxisDesign, out: Path) -> dict[str, Path]:
    """The PNG figures of a design (weights, steps, load steps, controller Bode plots)."""
    paths: dict[str, Path] = {}
    ax = d.axis
    Ts = d.options.sample_time
    ax30 = ax.with_(link_inertia=ax.link_inertia * ROBUSTNESS_INERTIA_FACTOR)
    v, p = d.velocity, d.position
    G = control.tf(axis_ss(ax)[0, 0])
    fam = d.options.weights
    paths["weights_velocity"] = plot_weights(
        G,
        v.continuous,
        v.weights.WS,
        v.weights.WT,
        out / "weights_velocity.png",
        title=f"velocity loop, {fam} weights: |S| and |T| against the bounds gamma/|W|",
        S_target=v.weights.S_target,
        T_target=v.weights.T_target,
        gamma=v.synthesis.gamma,
        discrete_loop=velocity_loop(ax, v.discrete, Ts=Ts).L,
    )
    Gp = position_plant_tf(ax, v.continuous)
    paths["weights_position"] = plot_weights(
        Gp,
        p.continuous,
        p.weights.WS,
        p.weights.WT,
        out / "weights_position.png",
        title=f"position loop, {fam} weights: |S| and |T| against the bounds gamma/|W|",
        S_target=p.weights.S_target,
        T_target=p.weights.T_target,
        gamma=p.synthesis.gamma,
        discrete_loop=position_loop(ax, v.discrete, p.discrete, Ts=Ts).L,
    )
    sets = controller_sets(d)

    def vel_curves(a, cs=sets):
        return _curves(cs, lambda cv, cp, T, F: velocity_loop(a, cv, Ts=T, prefilter=F), Ts, "velocity")

    # a prefilter does not change the load response: those sets would repeat their feedback's trace
    feedback_sets = [c for c in sets if c.velocity_prefilter is None]
    panels_load = [
        ("nominal link inertia", vel_curves(ax, feedback_sets)),
        ("+30 % link inertia", vel_curves(ax30, feedback_sets)),
    ]

    def pos_curves(a):
        return _curves(
            sets, lambda cv, cp, T, F: position_loop(a, cv, cp, Ts=T, velocity_prefilter=F), Ts, "position"
        )

    panels_v = [("nominal link inertia", vel_curves(ax)), ("+30 % link inertia", vel_curves(ax30))]
    paths["velocity_step"] = plot_responses(
        panels_v,
        out / "velocity_step.png",
        outputs=("motor_velocity", "link_velocity"),
        t_end=1.0,
        ylabel="velocity [rad/s]",
        row_ylabels=("motor velocity [rad/s]", "link velocity x Kr [rad/s]"),
        title=f"unit velocity step (1 rad/s), {fam} weights",
    )
    paths["velocity_load"] = plot_responses(
        panels_load,
        out / "velocity_load.png",
        outputs=("motor_velocity", "link_velocity"),
        input_index=1,
        t_end=2.0,
        ylabel="velocity deviation [rad/s]",
        row_ylabels=("motor velocity deviation [rad/s]", "link velocity x Kr deviation [rad/s]"),
        tail_output="motor_velocity",
        title=f"unit current step (1 A) at the plant input, velocity loop, {fam} weights",
        reference=None,
    )
    panels_p = [("nominal link inertia", pos_curves(ax)), ("+30 % link inertia", pos_curves(ax30))]
    paths["position_step"] = plot_responses(
        panels_p,
        out / "position_step.png",
        outputs=("motor_position", "link_position"),
        t_end=2.0,
        ylabel="position [rad]",
        row_ylabels=("motor position [rad]", "link position x Kr [rad]"),
        title=f"unit position step (1 rad), {fam} weights",
    )
    vel_c, pos_c = [], []
    for cs in sets:
        if cs.velocity_prefilter is not None:
            continue  # same feedback controller as the set without the prefilter
        vel_c.append((f"{cs.name('velocity')} continuous", cs.velocity, continuous_style(cs.color)))
        if cs.position is not None:
            pos_c.append((f"{cs.name('position')} continuous", cs.position, continuous_style(cs.color)))
        if cs.velocity_discrete is not None:
            vel_c.append((f"{cs.name('velocity')} discrete", cs.velocity_discrete, discrete_style(cs.color)))
        if cs.position_discrete is not None:
            pos_c.append((f"{cs.name('position')} discrete", cs.position_discrete, discrete_style(cs.color)))
    paths["bode"] = plot_bode(
        [
            ("velocity controller C_v: motor-velocity error -> current", "A/(rad/s)", vel_c),
            ("position controller C_p: motor-position error -> velocity ref.", "(rad/s)/rad", pos_c),
        ],
        out / "controllers_bode.png",
        title=f"controllers, {fam} weights",
    )
    front = v.prefilter_info.get("front") or []
    tg = v.prefilter_info.get("targets") or {}
    if front and math.isfinite(tg.get("link_settling_1pct_plus30", math.inf)):
        chosen = front[int(v.prefilter_info.get("front_chosen", 0))]
        paths["prefilter_front"] = plot_prefilter_front(
            front,
            out / "velocity_prefilter_front.png",
            nominal_target=tg["link_settling_1pct"],
            robust_target=tg["link_settling_1pct_plus30"],
            chosen=chosen,
            title=f"velocity prefilter candidates, {fam} weights (feedback fixed)",
        )
    return paths


def _fmt(x: Any, nd: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        if not math.isfinite(x):
            return "inf"
        return f"{x:.{nd}g}"
    return str(x)


#: Columns of the metrics table: (header, getter); a column whose key no row has is left out.
_COLUMNS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("motor os", ("motor", "overshoot")),
    ("link os", ("link", "overshoot")),
    ("link ts 2%", ("link", "settling_time")),
    ("link ts 1%", ("link", "settling_time_1pct")),
    ("slowest tau", ("slowest_time_constant",)),
    ("zeta_min", ("zeta_min",)),
    ("load IAE", ("load_iae",)),
    ("load rec.", ("load_recovery_time",)),
    ("disk m.", ("disk_margin",)),
    ("||S||", ("sensitivity_peak",)),
    ("||C S||", ("noise_gain",)),
)


def _get(m: dict, keys: tuple[str, ...]) -> Any:
    for k in keys:
        if not isinstance(m, dict) or k not in m:
            return KeyError
        m = m[k]
    return m


def _cell(m: dict, keys: tuple[str, ...]) -> str:
    v = _get(m, keys)
    if v is KeyError:
        return "-"
    if keys[-1].startswith("settling_time") and isinstance(m.get(keys[0]), dict):
        out = m[keys[0]]
        # a settling time equal to the horizon means the response never settled there
        flag = out.get("settled_1pct" if keys[-1].endswith("1pct") else "settled", True)
        if flag is False or v is None or (isinstance(v, float) and not math.isfinite(v)):
            return "not settled"
    return _fmt(v)


def metrics_table(rows: list[tuple[str, dict | None]]) -> list[str]:
    """Aligned text table (one line per loop / case) of metrics blocks (``LoopMetrics.as_dict``)."""
    present = [
        (h, keys)
        for h, keys in _COLUMNS
        if any(m is not None and _get(m, keys) is not KeyError for _, m in rows)
    ]
    body: list[list[str]] = []
    for name, m in rows:
        if m is None:
            body.append([name, "(not computed)"])
        elif not m.get("stable"):
            body.append([name, "UNSTABLE"])
        else:
            body.append([name] + [_cell(m, keys) for _, keys in present])
    header = ["loop / case"] + [h for h, _ in present]
    full = [r for r in body if len(r) == len(header)]
    widths = [max(len(r[i]) for r in [header] + full) for i in range(len(header))]
    sep = "  "

    def line(r: list[str]) -> str:
        if len(r) < len(header):  # UNSTABLE / not computed: one note after the name
            return f"{r[0]:<{widths[0]}}{sep}{r[1]}"
        return sep.join([f"{r[0]:<{widths[0]}}"] + [f"{c:>{w}}" for c, w in zip(r[1:], widths[1:])])

    out = [line(header), "-" * len(line(header))]
    out += [line(r) for r in body]
    out.append(
        "os: overshoot [-]; ts: settling time about the reference [s] (not settled: outside the band at the "
        "end of the simulated horizon); tau [s]; load: unit current step, IAE [rad], recovery [s]"
    )
    return out


def summary_text(d: AxisDesign) -> str:
    """Human-readable summary of a design (the CLI prints it)."""
    lines = []
    a = d.axis
    lines.append(
        f"axis: Jl = {a.link_inertia:.6g} kg m^2, K = {a.stiffness:.6g} N m/rad, Kr = {a.gear_ratio:.6g}; "
        f"weights: {d.options.weights}; Ts = {d.options.sample_time * 1e3:.3g} ms"
    )
    for L in (d.velocity, d.position):
        s = L.synthesis
        lines.append(
            f"{L.loop:8s} gamma_opt = {s.gamma_opt:.5g}, gamma = {s.gamma:.5g} "
            f"(||T_wz|| = {s.closed_loop_norm:.5g}, Riccati {_fmt(s.riccati_gamma, 5)}), "
            f"controller {s.controller_kind}, order {L.simplification.order_before} -> "
            f"{L.simplification.order_after}, crossover {L.crossover:.3g} rad/s"
        )
    rows = [
        (f"H-inf {L.loop} {k}", L.metrics[k].as_dict())
        for L in (d.velocity, d.position)
        for k in ("continuous", "discrete", "continuous_plus30", "discrete_plus30")
        if k in L.metrics
    ]
    gains = []
    for label, blk in (("reference PI", d.baseline), ("robust PI", d.robust_baseline)):
        if blk is None:
            continue
        v = blk.velocity
        text = f"{label}: kp = {v.kp:.4g} A s/rad, ki = {v.ki:.4g} rad/s, "
        text += f"setpoint weight b = {v.setpoint_weight:.3g}"
        if v.bounds is not None:
            bd = v.bounds
            text += (
                f"; held to zeta >= {bd.zeta_floor:.3g}, disk margin >= {bd.disk_margin_floor:.3g}, "
                f"noise gain <= {bd.noise_gain_ceiling:.3g} ({'met' if bd.feasible else 'NOT met'})"
            )
        gains.append(text)
        for k, m in v.metrics.items():
            rows.append((f"{label} velocity {k}", m.as_dict()))
        for k in ("continuous", "discrete"):
            rows.append((f"{label} velocity {k}, b-weighted", v.weighted_metrics[k].as_dict()))
        if blk.position is not None:
            for k, m in blk.position.metrics.items():
                rows.append((f"{label} + P position {k}", m.as_dict()))
    lines.extend(metrics_table(rows))
    lines.extend(gains)
    lines.append(f"elapsed {d.elapsed:.1f} s")
    return "\n".join(lines)
