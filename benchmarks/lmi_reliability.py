#!/usr/bin/env python
"""Reliability of ``hinfsyn_lmi`` on random Riccati-regular plants (seeded).

Usage::

    python benchmarks/lmi_reliability.py [--plants N] [--seed S] [--out DIR] [--no-before]

For every plant (see :func:`random_regular_plant` for how they are drawn) it runs

* the checked SB10FD gamma-bisection (:func:`lpv_hinf.synthesis.riccati.hinfsyn_riccati`),
  the reference optimum;
* ``hinfsyn_lmi`` with its defaults (back-off 1 %, explicit reconstruction, fallback ladder);
* unless ``--no-before``: ``hinfsyn_lmi(centring="sdp")`` (every backed-off ``(R, S)`` from
  the centring SDP, no cheap scaled centre) and
  ``hinfsyn_lmi(backoff=0, fallback=False, reconstruction="lmi")``, the behaviour before the
  fallback ladder (controller reconstructed at the optimum by the second SDP), for a
  before/after comparison in the same run;

and checks every returned controller independently of the synthesis: the closed loop is
assembled here from the plant and controller matrices (not with ``control.lft``), its poles
must lie in the open left half-plane, its AB13DD norm must not exceed the reported ``gamma``
and the Hamiltonian test (:func:`lpv_hinf.lti.norms.hinf_level_certified`) must certify
``||T_wz||_inf < gamma (1 + 1e-6)``.

Writes ``DIR/lmi_reliability.json`` (every plant: seed, sizes, gammas, times, failure
reason) and ``DIR/lmi_reliability.md`` (summary).  BLAS pools are limited to one thread.
"""

from __future__ import annotations

import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_k] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402

from lpv_hinf.errors import LpvHinfError  # noqa: E402
from lpv_hinf.lti.norms import hinf_level_certified, hinf_norm  # noqa: E402
from lpv_hinf.synthesis.lmi import hinfsyn_lmi  # noqa: E402
from lpv_hinf.synthesis.riccati import hinfsyn_riccati  # noqa: E402

warnings.filterwarnings("ignore", message="Solution may be inaccurate")


@dataclass(frozen=True)
class RandomPlant:
    """A generalized plant with one measurement and one control (last), and how it was drawn."""

    P: control.StateSpace
    seed: int
    n: int
    nw: int
    nz: int
    open_loop_unstable: bool


def _imag_axis_zeros(A, B, C, D, tol: float = 1e-3) -> bool:
    """True when ``[A - sI, B; C, D]`` (full column rank assumed) loses rank on the imaginary axis."""
    from scipy.linalg import eigvals

    n, m = B.shape
    p = C.shape[0]
    # invariant zeros of a tall system: square it with a random left compression
    rng = np.random.default_rng(0)
    if p > m:
        T = np.linalg.qr(rng.standard_normal((p, m)))[0].T
        C, D = T @ C, T @ D
    elif p < m:  # wide: compress the inputs
        T = np.linalg.qr(rng.standard_normal((m, p)))[0]
        B, D = B @ T, D @ T
    k = B.shape[1]
    M = np.block([[A, B], [C, D]])
    N = np.block([[np.eye(n), np.zeros((n, k))], [np.zeros((k, n)), np.zeros((k, k))]])
    z = eigvals(M, N)
    z = z[np.isfinite(z)]
    return bool(np.any(np.abs(z.real) <= tol * (1.0 + np.abs(z))))


def _stabilizable(A, B, margin: float = 0.1) -> bool:
    """PBH test with a margin: ``sigma_min([A - lam I, B]) >= margin`` for every mode with Re(lam) >= -0.1."""
    ev = np.linalg.eigvals(A)
    n = A.shape[0]
    for lam in ev[ev.real >= -0.1]:
        M = np.hstack([A - lam * np.eye(n), B])
        if np.linalg.svd(M, compute_uv=False)[-1] < margin:
            return False
    return True


def random_regular_plant(seed: int, *, n_range: tuple[int, int] = (3, 8)) -> RandomPlant:
    """Draw a random generalized plant that meets the Riccati (Glover-Doyle) assumptions.

    From ``numpy.random.default_rng(seed)``: ``n`` states uniform in ``n_range``, 1-3
    disturbances ``w`` and 1-3 errors ``z``, one control and one measurement.
    ``A`` is Gaussian (entries N(0, 1/n)) shifted so that its spectral abscissa is
    uniform in [-1, 1] (about half the plants are open-loop unstable); ``B1, B2, C1,
    C2`` Gaussian; ``D11`` Gaussian scaled by 0.5 on half the plants, else zero;
    ``D12``, ``D21`` Gaussian (full rank with probability one; rejected if nearly
    zero); ``D22 = 0``.  A draw is rejected and redrawn (next sub-seed) unless
    ``(A, B2)`` is stabilizable, ``(C2, A)`` detectable and neither
    ``[A - jwI, B2; C1, D12]`` nor ``[A - jwI, B1; C2, D21]`` loses rank on the
    imaginary axis -- the assumptions of the Riccati method, so that the checked
    SB10FD bisection is a valid reference.  Two quantitative margins keep the
    problems well posed: every mode with ``Re(lam) >= -0.1`` has a PBH margin
    ``sigma_min([A - lam I, B2]) >= 0.1`` (and the dual for ``C2``) -- an almost
    uncontrollable unstable mode drives the optimum to 1e4-1e5, where no interior-point
    solver of the LMIs converges -- and the invariant zeros keep a relative distance
    of 1e-3 from the imaginary axis.  One-block problems (``nw = nz = 1``) are left
    out: with ``D12``, ``D21`` invertible their infimum can be 0 (not attained).
    """
    for sub in range(1000):
        rng = np.random.default_rng([seed, sub])
        n = int(rng.integers(n_range[0], n_range[1] + 1))
        nw = int(rng.integers(1, 4))
        nz = int(rng.integers(1, 4))
        if nw == 1 and nz == 1:
            continue  # one-block problem: its infimum can be 0 (not attained)
        A = rng.standard_normal((n, n)) / math.sqrt(n)
        A = A - (np.max(np.linalg.eigvals(A).real) - rng.uniform(-1.0, 1.0)) * np.eye(n)
        B1 = rng.standard_normal((n, nw))
        B2 = rng.standard_normal((n, 1))
        C1 = rng.standard_normal((nz, n))
        C2 = rng.standard_normal((1, n))
        D11 = 0.5 * rng.standard_normal((nz, nw)) if rng.random() < 0.5 else np.zeros((nz, nw))
        D12 = rng.standard_normal((nz, 1))
        D21 = rng.standard_normal((1, nw))
        if np.linalg.norm(D12) < 0.1 or np.linalg.norm(D21) < 0.1:
            continue
        if not (_stabilizable(A, B2) and _stabilizable(A.T, C2.T)):
            continue
        if _imag_axis_zeros(A, B2, C1, D12) or _imag_axis_zeros(A, B1, C2, D21):
            continue
        B = np.hstack([B1, B2])
        C = np.vstack([C1, C2])
        D = np.block([[D11, D12], [D21, np.zeros((1, 1))]])
        return RandomPlant(
            P=control.ss(A, B, C, D),
            seed=seed,
            n=n,
            nw=nw,
            nz=nz,
            open_loop_unstable=bool(np.max(np.linalg.eigvals(A).real) >= 0),
        )
    raise RuntimeError(f"no regular plant for seed {seed}")


def closed_loop_matrices(P: control.StateSpace, K: control.StateSpace, nmeas: int, ncon: int):
    """``lft(P, K)`` (``u = K y``) assembled from the matrices, independently of ``control.lft``."""
    A, B, C, D = (np.asarray(m, float) for m in (P.A, P.B, P.C, P.D))
    nw, nz = B.shape[1] - ncon, C.shape[0] - nmeas
    B1, B2, C1, C2 = B[:, :nw], B[:, nw:], C[:nz], C[nz:]
    D11, D12, D21, D22 = D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:]
    AK, BK, CK, DK = (np.asarray(m, float) for m in (K.A, K.B, K.C, K.D))
    E = np.linalg.inv(np.eye(ncon) - DK @ D22)  # u = E (CK xk + DK C2 x + DK D21 w)
    F = np.eye(nmeas) + D22 @ E @ DK  # y = F (C2 x + D21 w) + D22 E CK xk
    Acl = np.block([[A + B2 @ E @ DK @ C2, B2 @ E @ CK], [BK @ F @ C2, AK + BK @ D22 @ E @ CK]])
    Bcl = np.vstack([B1 + B2 @ E @ DK @ D21, BK @ F @ D21])
    Ccl = np.hstack([C1 + D12 @ E @ DK @ C2, D12 @ E @ CK])
    Dcl = D11 + D12 @ E @ DK @ D21
    return Acl, Bcl, Ccl, Dcl


def independent_check(P: control.StateSpace, K: control.StateSpace, gamma: float) -> tuple[str | None, float]:
    """``(failure reason or None, closed-loop norm)`` for the controller of a 1x1 loop."""
    Acl, Bcl, Ccl, Dcl = closed_loop_matrices(P, K, 1, 1)
    if not all(np.all(np.isfinite(m)) for m in (Acl, Bcl, Ccl, Dcl)):
        return "closed loop not finite", math.nan
    if np.max(np.linalg.eigvals(Acl).real) >= 0:
        return "closed loop unstable", math.inf
    CL = control.ss(Acl, Bcl, Ccl, Dcl)
    norm = hinf_norm(CL)[0]
    if not norm <= gamma * (1.0 + 1e-6):
        return f"closed-loop norm {norm:.6g} > reported gamma {gamma:.6g}", norm
    if not hinf_level_certified(CL, gamma * (1.0 + 1e-6)):
        return f"Hamiltonian test does not certify gamma {gamma:.6g}", norm
    return None, norm


def run_plant(
    rp: RandomPlant, *, before: bool = True, after_kw: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Every measurement for one plant (see the module docstring); ``after_kw``: options of "after"."""
    row: dict[str, Any] = {
        "seed": rp.seed,
        "n": rp.n,
        "nw": rp.nw,
        "nz": rp.nz,
        "open_loop_unstable": rp.open_loop_unstable,
    }
    t0 = time.perf_counter()
    ric = hinfsyn_riccati(rp.P, 1, 1, rtol=1e-6)
    row["riccati_time"] = time.perf_counter() - t0
    row["riccati_gamma"] = ric.gamma
    variants = [("after", dict(after_kw or {}))]
    if before:
        variants.append(("after, SDP centre", {"centring": "sdp"}))
        variants.append(("before", {"backoff": 0.0, "fallback": False, "reconstruction": "lmi"}))
    for name, kw in variants:
        t0 = time.perf_counter()
        try:
            res = hinfsyn_lmi(rp.P, 1, 1, **kw)
        except LpvHinfError as exc:
            row[name] = {"ok": False, "reason": f"raised: {exc}", "time": time.perf_counter() - t0}
            continue
        dt = time.perf_counter() - t0
        reason, norm = independent_check(rp.P, res.controller, res.gamma)
        row[name] = {
            "ok": reason is None,
            "reason": reason,
            "time": dt,
            "gamma_opt": res.gamma_opt,
            "gamma": res.gamma,
            "closed_loop_norm": norm,
            "gamma_opt_vs_riccati": res.gamma_opt / ric.gamma - 1.0,
            "backoff_used": res.info.get("backoff_used"),
            "reconstruction": res.info.get("reconstruction"),
            "centre": res.info.get("centre"),
            "attempts": len(res.info.get("attempts", [])),
            "max_controller_pole": res.info.get("max_controller_pole"),
        }
    return row


def summarize(rows: list[dict[str, Any]], variant: str) -> dict[str, Any]:
    got = [r for r in rows if variant in r]
    ok = [r for r in got if r[variant]["ok"]]
    dg = np.array([abs(r[variant]["gamma_opt_vs_riccati"]) for r in got if "gamma_opt" in r[variant]])
    ratio = np.array([r[variant]["time"] / r["riccati_time"] for r in got])
    used = [r[variant].get("backoff_used") for r in ok]
    return {
        "plants": len(got),
        "verified": len(ok),
        "share_verified": len(ok) / max(1, len(got)),
        "failures": [
            {"seed": r["seed"], "n": r["n"], "reason": r[variant]["reason"]}
            for r in got
            if not r[variant]["ok"]
        ],
        "gamma_opt_rel_dev_max": float(dg.max()) if dg.size else math.nan,
        "gamma_opt_rel_dev_median": float(np.median(dg)) if dg.size else math.nan,
        "gamma_opt_rel_dev_p99": float(np.quantile(dg, 0.99)) if dg.size else math.nan,
        "time_median": float(np.median([r[variant]["time"] for r in got])),
        "time_ratio_to_riccati_median": float(np.median(ratio)),
        "time_ratio_to_riccati_p90": float(np.quantile(ratio, 0.9)),
        "backoff_used_counts": {str(b): used.count(b) for b in sorted(set(u for u in used if u is not None))},
        "centre_counts": {
            m: sum(1 for r in ok if r[variant].get("centre") == m)
            for m in sorted({r[variant].get("centre") for r in ok} - {None})
        },
        "max_controller_pole_median": float(np.median([r[variant]["max_controller_pole"] for r in ok]))
        if ok
        else math.nan,
        "reconstruction_counts": {
            m: sum(1 for r in ok if r[variant].get("reconstruction") == m)
            for m in sorted({r[variant].get("reconstruction") for r in ok} - {None})
        },
    }


def _markdown(meta: dict[str, Any], summ: dict[str, dict[str, Any]]) -> str:
    lines = [
        "# hinfsyn_lmi on random Riccati-regular plants",
        "",
        f"Command: `{meta['command']}`; {meta['plants']} plants, "
        f"seeds {meta['seed']}..{meta['seed'] + meta['plants'] - 1}; "
        f"{meta['date']}; {meta['machine']}; total {meta['wall_time']:.0f} s. "
        "Timings were taken on a shared 2-core machine (other jobs running): read the ratios, "
        "not the absolute times.",
        "",
        "| variant | verified | share | max abs(gamma_opt/riccati - 1) | median | "
        "median time [s] | median time / Riccati bisection |",
        "|---|---|---|---|---|---|---|",
    ]
    for v, s in summ.items():
        lines.append(
            f"| {v} | {s['verified']}/{s['plants']} | {100 * s['share_verified']:.2f} % | "
            f"{s['gamma_opt_rel_dev_max']:.2e} | {s['gamma_opt_rel_dev_median']:.2e} | "
            f"{s['time_median']:.3f} | {s['time_ratio_to_riccati_median']:.1f} |"
        )
    lines.append("")
    for v, s in summ.items():
        lines.append(f"## {v}: failures ({len(s['failures'])})")
        lines.append("")
        if not s["failures"]:
            lines.append("none")
        for f in s["failures"]:
            lines.append(f"- seed {f['seed']} (n = {f['n']}): {f['reason']}")
        lines.append("")
        if s["backoff_used_counts"]:
            lines.append(
                f"back-off that delivered the controller: {s['backoff_used_counts']}; "
                f"reconstruction: {s['reconstruction_counts']}; centre: {s['centre_counts']}; "
                f"median largest controller pole {s['max_controller_pole_median']:.3g}"
            )
            lines.append("")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/lmi_reliability"))
    ap.add_argument("--no-before", action="store_true")
    ap.add_argument(
        "--normalize", action="store_true", help="'after' with normalize=True (normalized stage-1 variables)"
    )
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    rows = []
    for i in range(args.plants):
        rp = random_regular_plant(args.seed + i)
        rows.append(
            run_plant(rp, before=not args.no_before, after_kw={"normalize": True} if args.normalize else None)
        )
        if (i + 1) % 50 == 0:
            s = summarize(rows, "after")
            print(f"{i + 1} plants: after {s['verified']}/{s['plants']} verified", flush=True)
    variants = ["after"] + ([] if args.no_before else ["after, SDP centre", "before"])
    summ = {v: summarize(rows, v) for v in variants}
    meta = {
        "command": "python benchmarks/lmi_reliability.py "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        "plants": args.plants,
        "seed": args.seed,
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{platform.machine()} {os.cpu_count()} cores, python {platform.python_version()}",
        "wall_time": time.perf_counter() - t_all,
    }
    (args.out / "lmi_reliability.json").write_text(
        json.dumps({"meta": meta, "summary": summ, "plants": rows}, separators=(",", ":"))
    )
    (args.out / "lmi_reliability.md").write_text(_markdown(meta, summ))
    print(_markdown(meta, summ))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
