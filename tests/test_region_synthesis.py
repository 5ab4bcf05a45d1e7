"""Region-constrained H-infinity synthesis on plants where the back-off solution alone fails.

Two four-block velocity plants of a random axis (tests/data/region_velocity_plants.json,
captured from ``lpv-hinf design --weights four-block``) on which ``hinfsyn_lmi`` with an
LMI damping region used to raise "reconstructed controller does not stabilise the plant":
the smallest controller variables at the requested back-off give a controller that does
not stabilise the plant.  The region path now climbs the back-off ladder and tries the
optimum's own solution last; what it returns is checked here independently of the
synthesis: the closed loop's poles (numpy) against the damping floor, its norm
(python-control's frequency response on a dense grid) against the reported level, and the
level against the unconstrained Riccati optimum (a region can only raise it).  With the
pole radius the four-block design now adds (the Nyquist frequency), the first rung
verifies and the Hamiltonian test certifies the level.
"""

from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np
import pytest

from lpv_hinf import hinfsyn_lmi
from lpv_hinf.lti.norms import hinf_level_certified
from lpv_hinf.synthesis.pole_region import PoleRegion
from lpv_hinf.synthesis.riccati import hinfsyn_riccati

DATA = json.loads((Path(__file__).resolve().parent / "data" / "region_velocity_plants.json").read_text())


@pytest.mark.parametrize("name", sorted(DATA["plants"]))
def test_a_verified_region_controller_where_the_back_off_solution_fails(name):
    d = DATA["plants"][name]
    P = control.ss(*(np.array(d[k], float) for k in "ABCD"))
    region = PoleRegion(min_damping=d["min_damping"])
    res = hinfsyn_lmi(P, d["nmeas"], d["ncon"], solver=d["solver"], backoff=d["backoff"], pole_region=region)
    CL = P.lft(res.controller, d["ncon"], d["nmeas"])
    poles = np.linalg.eigvals(np.asarray(CL.A))
    assert np.max(poles.real) < 0
    zeta = -poles.real / np.abs(poles)
    assert np.min(zeta) >= d["min_damping"] * (1 - 1e-3)
    # the norm by a dense sweep up to a decade above the fastest closed-loop pole (the
    # controllers found without a radius bound have poles near 1e9 rad/s: the Hamiltonian
    # test is not reliable on such a loop, see the next test)
    top = np.log10(10 * np.max(np.abs(poles)))
    w = np.logspace(-3, top, 40000)
    peak = np.max(np.abs(CL(1j * w)).reshape(-1, w.size), axis=1).max()
    assert peak <= res.gamma * (1 + 1e-3)
    ric = hinfsyn_riccati(P, d["nmeas"], d["ncon"])
    assert res.gamma >= ric.gamma * (1 - 1e-3)
    # the rungs tried before the accepted one are recorded with their reasons
    tried = res.info["attempts"]
    assert tried[-1]["reason"] is None and all(a["reason"] for a in tried[:-1])
    assert res.info["backoff_used"] in {a["backoff"] for a in tried}


@pytest.mark.parametrize("name", sorted(DATA["plants"]))
def test_a_pole_radius_at_nyquist_gives_a_well_conditioned_controller_at_the_first_rung(name):
    # the region of the four-block design also bounds the closed-loop poles by the Nyquist
    # frequency of the implementation (Ts = 0.5 ms): then the requested back-off already
    # verifies, the controller's poles stay below the radius and the Hamiltonian test
    # certifies the level
    d = DATA["plants"][name]
    P = control.ss(*(np.array(d[k], float) for k in "ABCD"))
    radius = np.pi / 5e-4
    region = PoleRegion(min_damping=d["min_damping"], max_frequency=radius)
    res = hinfsyn_lmi(P, d["nmeas"], d["ncon"], solver=d["solver"], backoff=d["backoff"], pole_region=region)
    assert res.info["backoff_used"] == d["backoff"]
    CL = P.lft(res.controller, d["ncon"], d["nmeas"])
    poles = np.linalg.eigvals(np.asarray(CL.A))
    assert np.max(np.abs(poles)) <= radius * (1 + 1e-3)
    assert np.max(np.abs(np.linalg.eigvals(np.asarray(res.controller.A)))) <= radius
    assert hinf_level_certified(CL, res.gamma * (1 + 1e-3))
