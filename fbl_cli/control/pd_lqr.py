"""The thesis's PD-LQR: PD outer loop for tracking, LQR inner loop on a balanced-reduced linear model
with a Kalman estimator for vibration (thesis ch. 4-5; docs/thesis.md#pd-lqr-kalman-estimator-balanced-reduction-sec-503).

Design: trim at ``operating_angle``, release the motor (torque input, rotor J N^2 included),
linearise to the chosen outputs (deflections in micrometres), balanced truncation with the unstable
part kept exactly, LQR Q = state_weight I, R = input_weight on the reduced states, and a discrete
Kalman estimator (Qn, Rn) at the sample time. The LQR acts on the deviation from the reference's
steady state, x_hat - Nx (r - r_op) (``form='deviation'``), or regulates x_hat to zero, the literal
thesis form. Gravity compensation supplies the steady torque, so the feedforward Nu r is used only
without it.
"""

from __future__ import annotations

import numpy as np

from fbl_cli import multibody as mb
from fbl_cli.control import lti
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import PDLQRController, Study
from fbl_cli.control.controllers import PD
from fbl_cli.control.estimation import DiscreteEstimatorLQR, lqr_gain, reference_steady_state
from fbl_cli.control.plant import Plant, PoseTables
from fbl_cli.control.reduction import (MARGIN, REPRESENTED, balanced_reduction, channel_errors, discretise,
                                       frequency_response_comparison, step_comparison)
from fbl_cli.dynamics.trim import operating_point

MICRO = 1e6  # deflection outputs enter the design in micrometres, angles in radians


def reduced_plant(study: Study, pattern: str, spec: PDLQRController, rotor: float):
    """Trim at the operating angle, release the motor, linearise to the outputs (deflections in um) and
    reduce: (holding torque, output values there, output scales, full model, ReductionResult). A generic
    study's operating angle is its driven joint's (``control.generic.joint_operating_point``)."""
    if study.links is None:  # a generic study: its plant with the driven joint held there (control.generic)
        from fbl_cli.control.generic import joint_operating_point

        op = joint_operating_point(study, spec.operating_angle, list(spec.outputs))
    else:
        op = operating_point(study, pattern, spec.operating_angle, list(spec.outputs), rotor)
    if not op.success:
        raise ValueError(f"trim at q = {spec.operating_angle:g} rad: {op.message}")
    sensors = {s.name: s for s in op.built.sensors}
    q_op, model = op.equilibrium.q, op.built.model
    zero = np.zeros_like(q_op)
    y_op = np.array([sensors[o].value(model, q_op, zero, op.equilibrium.lam) for o in spec.outputs])
    scale = np.array([MICRO if sensors[o].unit == "m" else 1.0 for o in spec.outputs])
    full = op.linear.state_space()
    full = type(full)(full.A, full.B, scale[:, None] * full.C, scale[:, None] * full.D)
    if spec.order is not None and spec.order > full.nstates:
        raise ValueError(f"controllers.{spec.name}.order {spec.order} exceeds the model's {full.nstates} states")
    try:
        red = balanced_reduction(full, order=spec.order, threshold=spec.hsv_threshold)
    except ValueError:
        if np.all(np.linalg.eigvals(np.asarray(full.A)).real >= -MARGIN):  # e.g. a generic study's undamped links
            raise ValueError(f"balanced reduction: none of the linear model's {full.nstates} states decays faster "
                             f"than {MARGIN:g} 1/s (undamped or unstable), so there is no stable part to reduce; "
                             "give the flexible links damping") from None
        raise
    if not red.success:
        raise ValueError(f"balanced reduction: {red.message}")
    return op.holding_torque, y_op, scale, full, red


class PDLQR(PD):
    """PD (as ``PD``) plus u_lqr = -K (x_hat - Nx dr) (+ Nu dr) from a discrete Kalman estimate."""

    def __init__(self, spec: PDLQRController, study: Study, tables: PoseTables, reference: Reference,
                 plant: Plant, limit: float, cache: dict):
        super().__init__(spec, study, tables, reference)
        self.limit = limit
        pattern = plant.built.pattern
        mb.sensors_named(plant.built.sensors, spec.outputs, f"controllers.{spec.name}.outputs ({pattern})")
        key = (spec.operating_angle, spec.outputs, spec.order, spec.hsv_threshold)
        if key not in cache:  # controllers that share a design point share its trim and reduction
            cache[key] = reduced_plant(study, pattern, spec, plant.reflected_inertia)
        self.u_op, self.y_op, self.scale, full, red = cache[key]
        sys_r = red.reduced
        K = lqr_gain(discretise(sys_r, spec.sample_time), spec.state_weight, spec.input_weight).gain
        angle = "coupler_angle" if spec.feedback == "coupler" else "motor_angle"
        tracked = list(spec.outputs).index(angle) if angle in spec.outputs else None
        if spec.form == "deviation":
            if tracked is None:
                raise ValueError(f"controllers.{spec.name}.outputs must include the fed-back angle for the "
                                 "deviation form")
            Nx, Nu = reference_steady_state(sys_r, tracked)
            if spec.gravity_compensation != "none":
                Nu = np.zeros_like(Nu)
        else:
            Nx = Nu = None
        self.regulator = DiscreteEstimatorLQR.design(sys_r, K, spec.process_noise, spec.measurement_noise,
                                                     spec.sample_time, Nx=Nx, Nu=Nu)
        self.tracked_output = tracked
        self.measures = tuple(dict.fromkeys(self.measures + tuple(spec.outputs)))
        self._last_u = 0.0
        self.design = self._design_data(full, red, K, spec)

    def _design_data(self, full, red, K, spec) -> dict:
        """Hankel values, Bode magnitudes (first output, full against reduced), closed-loop poles."""
        omega = np.logspace(-1, 5, 300)
        bode = frequency_response_comparison(full, red.reduced, omega)
        steps = step_comparison(full, red.reduced, np.linspace(0.0, 0.3, 301))
        reg = self.regulator
        phi_r, _ = reg.closed_loop(reg.Ad, reg.Bd, reg.C, reg.D)
        fd = discretise(full, spec.sample_time)
        phi_f, _ = reg.closed_loop(np.asarray(fd.A), np.asarray(fd.B), np.asarray(fd.C), np.asarray(fd.D))
        channels = channel_errors(bode)
        quality = {}
        for name, c in zip(spec.outputs, channels):
            quality[f"reduction_median_error_{name} [-]"] = c.median_error
            quality[f"reduction_max_error_{name} [-]"] = c.max_error
            quality[f"reduction_max_error_frequency_{name} [rad/s]"] = c.max_error_frequency
        warnings = [f"the reduced model does not represent {name} (median frequency-response error "
                    f"{c.median_error:.1%} > {REPRESENTED:.0%}, {c.max_error:.3g} at {c.max_error_frequency:.3g} "
                    "rad/s), yet the estimator uses it" for name, c in zip(spec.outputs, channels) if not c.represented]
        to_s = lambda z: np.log(z.astype(complex)) / spec.sample_time  # noqa: E731  z = e^(s dt)
        radius = float(np.max(np.abs(np.linalg.eigvals(phi_f))))
        return {"hankel_singular_values": red.hsv, "kept_stable_order": red.stable_order,
                "unstable_order": red.unstable_order, "reduced_order": red.reduced.nstates,
                "full_order": full.nstates, "error_bound": red.error_bound, "omega": omega,
                "full_magnitude": np.abs(bode.full[:, 0, :]), "reduced_magnitude": np.abs(bode.reduced[:, 0, :]),
                "outputs": list(spec.outputs), "step_time": steps.t, "full_step": steps.full[:, :, 0],
                "reduced_step": steps.reduced[:, :, 0], "step_message": steps.message, "lqr_gain": K.ravel(),
                **quality, "channel_median_error": [c.median_error for c in channels], "warnings": warnings,
                "closed_loop_poles_reduced": to_s(np.linalg.eigvals(phi_r)),
                "closed_loop_poles_full": to_s(np.linalg.eigvals(phi_f)),
                "regulator_spectral_radius_full": radius, "regulator_stable_on_full_model": radius < 1.0,
                "open_loop_unstable_poles": np.sort_complex(np.linalg.eigvals(np.asarray(full.A))[
                    np.linalg.eigvals(np.asarray(full.A)).real > 0])}

    def reset(self):
        super().reset()
        self.regulator.reset()
        self._last_u = 0.0

    def update(self, t: float, y: dict[str, float]) -> float:
        u_pd = super().update(t, y)
        dy = self.scale * (np.array([y[o] for o in self.spec.outputs]) - self.y_op)
        r, _ = self.tracked(t, y)
        dr = r - self.y_op[self.tracked_output] if self.tracked_output is not None else 0.0
        u_lqr = float(self.regulator.update(dy, self._last_u - self.u_op, dr)[0])
        u = u_pd + u_lqr
        self._last_u = float(np.clip(u, -self.limit, self.limit))
        self._last["lqr [N m]"] = u_lqr
        return u

    def linear_form(self, q: float) -> lti.Discrete:
        """The command's deviation [N m] per deviation of the measurements (``measures``) at a pose q held by
        the reference, unsaturated: the PD's form plus the estimator-regulator on the scaled outputs, whose
        time update uses the last total command u[k-1] (as ``update``). States: the PD's, x_hat[k-1|k-1],
        u[k-1]; with F = (I - M C) Ad, G = (I - M C) Bd - M D: x_hat[k|k] = F x_hat + G u[k-1] + M S y,
        u[k] = u_pd - K x_hat[k|k], S the outputs' selection and scale."""
        pd, reg = super().linear_form(q), self.regulator
        S = np.zeros((len(self.spec.outputs), len(self.measures)))
        for i, name in enumerate(self.spec.outputs):
            S[i, self.measures.index(name)] = self.scale[i]
        IMC = np.eye(reg.Ad.shape[0]) - reg.M @ reg.C
        F, G, MS = IMC @ reg.Ad, IMC @ reg.Bd - reg.M @ reg.D, reg.M @ S
        n_p, n_r = pd.n_states, F.shape[0]
        C = np.hstack([pd.C, -reg.K @ F, -reg.K @ G])
        D = pd.D - reg.K @ MS
        A = np.block([[pd.A, np.zeros((n_p, n_r + 1))], [np.zeros((n_r, n_p)), F, G], [C]])
        return lti.Discrete(A, np.vstack([pd.B, MS, D]), C, D)
