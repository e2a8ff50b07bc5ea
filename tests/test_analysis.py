"""Analyses on the thesis six-bar: linear plant about an operating point against the nonlinear model."""

import control
import numpy as np
import pytest

from fbl_cli import multibody as mb
from fbl_cli.analysis.trim import operating_point
from fbl_cli.io import load_study


@pytest.fixture(scope="module")
def thesis():
    return load_study("studies/thesis.yaml")


def test_linear_plant_matches_nonlinear_torque_step(thesis):
    """FFR-RR released at q = 0.8 rad: a torque step of 1 % of the holding torque, linear vs nonlinear."""
    op = operating_point(thesis, "FFR-RR", 0.8, outputs=["motor_angle", "coupler_angle"])
    assert op.success, op.message
    model, eqm = op.built.model, op.equilibrium
    sys = op.linear.state_space()
    assert sys.ninputs == 1 and sys.noutputs == 2
    du = 0.01 * op.holding_torque
    T, h = 0.06, 2e-4
    t = np.arange(0.0, T + h / 2, h)
    lin = control.forced_response(sys, t, np.full_like(t, du)).outputs[0]
    res = mb.simulate(model, T, step=h, q0=eqm.q, rho_inf=1.0,
                      controller=lambda t, q, v: np.array([op.holding_torque + du]))
    assert res.success
    angle = next(s for s in op.built.sensors if s.name == "motor_angle")
    nonlin = res.sensor(model, angle) - angle.value(model, eqm.q, np.zeros_like(eqm.q), eqm.lam)
    err = np.max(np.abs(np.interp(t, res.t, nonlin) - lin))
    assert np.max(np.abs(lin)) > 0
    assert err < 0.02 * np.max(np.abs(lin))
