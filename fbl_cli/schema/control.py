"""Closed-loop control of the six-bar: the step reference, the loop's timing and the controllers compared."""

from __future__ import annotations

import math
from typing import Annotated, Literal, Optional, Union

from pydantic import Field, ValidationInfo, field_validator, model_serializer, model_validator

from fbl_cli.schema.base import SafeName, _Model
from fbl_cli.schema.uncertainty import Uncertainty


class Step(_Model):
    """One step of the closed-loop reference."""

    at: float = Field(..., ge=0, description="Time of the step [s]")
    target: float = Field(..., description="Motor angle the reference jumps to [rad]")


def _finite(value: float, what: str) -> float:
    if not math.isfinite(value):
        raise ValueError(f"{what} must be a finite number; got {value}")
    return value


class _Controller(_Model):
    """Fields every controller has."""

    name: SafeName = Field(..., min_length=1, description="Name used in outputs (its time series file "
                                                          "<name>_timeseries.csv; one file name: "
                                                          "printable, no / \\ or '..', at most 100 characters) "
                                                          "and on the command line [-]")
    sample_time: Optional[float] = Field(
        None, gt=0, description="Controller sample time (zero-order hold on its output); None: the integrator "
                                "step, so the controller acts every step [s]")
    gravity_compensation: Literal["exact", "thesis", "none"] = Field(
        "exact", description="Gravity torque added to the command: static torque from trims along q, "
                             "the thesis's eq. 4.12, or none [-]")

    @field_validator("sample_time")
    @classmethod
    def _finite_sample(cls, value: Optional[float]) -> Optional[float]:
        return None if value is None else _finite(value, "sample_time")


class PDController(_Controller):
    """The thesis's PD: T = Kp e + Kd N s/(s + N) e (+ gravity), on the motor or on the coupler angle."""

    type: Literal["pd"] = Field("pd", description="Controller kind [-]")
    feedback: Literal["actuator", "coupler"] = Field(
        "actuator", description="Measured angle fed back: motor angle q, or coupler angle theta2 with the "
                                "reference mapped through theta2(q) [-]")
    kp: float = Field(2.0, ge=0, description="Proportional gain Kp [N m/rad]")
    kd: float = Field(0.0667, ge=0, description="Derivative gain Kd [N m s/rad]")
    derivative_filter: float = Field(100.0, gt=0, description="Derivative filter coefficient N [1/s]")
    derivative_on: Literal["error", "measurement"] = Field(
        "error", description="Differentiate the error (the thesis) or the measurement only [-]")

    @field_validator("kp", "kd", "derivative_filter")
    @classmethod
    def _finite_gain(cls, value: float) -> float:
        return _finite(value, "gain")


class PDLQRController(PDController):
    """PD outer loop plus an LQR inner loop on a balanced-reduced linear model with a Kalman estimator."""

    type: Literal["pd_lqr"] = Field("pd_lqr", description="Controller kind [-]")
    operating_angle: float = Field(0.7854, description="Motor angle of the trim the plant is linearised at [rad]")
    outputs: tuple[SafeName, ...] = Field(
        ("motor_angle", "coupler_angle", "b_horizontal_deflection"),
        description="Sensors the estimator measures (deflections in um inside the design) [-]")
    order: Optional[int] = Field(4, ge=1, description="Reduced order (stable + unstable states); "
                                                      "None: use hsv_threshold [-]")
    hsv_threshold: Optional[float] = Field(
        None, gt=0, lt=1, description="Keep Hankel singular values above this fraction of the largest [-]")
    state_weight: float = Field(100.0, gt=0, description="LQR Q = state_weight * I [-]")
    input_weight: float = Field(1.0, gt=0, description="LQR R [-]")
    process_noise: float = Field(1.0, gt=0, description="Kalman Qn [-]")
    measurement_noise: float = Field(0.01, gt=0, description="Kalman Rn [-]")
    form: Literal["deviation", "literal"] = Field(
        "deviation", description="LQR on x_hat - Nx r with feedforward Nu r, or the thesis's literal "
                                 "regulation of x_hat to zero [-]")

    @field_validator("state_weight", "input_weight", "process_noise", "measurement_noise")
    @classmethod
    def _finite_weight(cls, value: float) -> float:
        return _finite(value, "weight")

    @model_validator(mode="after")
    def _one_order(self) -> "PDLQRController":
        if (self.order is None) == (self.hsv_threshold is None):
            raise ValueError("give exactly one of order or hsv_threshold")
        return self


class DesignedController(_Controller):
    """This tool's design: a shaped reference, its rigid inverse-dynamics torque as feedforward, PD feedback
    on q set for the inertia the motor sees at the toggle, coupler-angle feedback that holds the four-bar
    there (scheduled to fade away from it), and a lead network that cancels the command filter's lag in the
    feedback path; with ``inertia_schedule`` the motor loop's gains follow the inertia the motor sees. The defaults
    (10 Hz, damping 0.6, a 0.04 s target rise, coupler_span 0.3 rad, inertia_schedule; issue 14 item 6) give a
    delay margin of 7.9 ms or more at every pose the loop analysis finds stable (10.0 ms at the rest by the
    toggle; 20 Hz, 0.07 s and no schedule gave 2.4 ms, the nonlinear loop at the toggle lost at 2.2 ms;
    benchmarks/designed_tradeoff.py). By default it also estimates the loop gain over the first move and scales its
    feedforward and feedback by it away from the toggle (gain_window, gain_fade): no runaway over the thesis's
    uncertainty set (8 corners and 1 of 200 Monte Carlo cases without it)."""

    type: Literal["designed"] = Field("designed", description="Controller kind [-]")
    move_time: Optional[float] = Field(
        None, gt=0, description="Duration of each shaped (quintic) move; None: the longer of what "
                                "target_rise_time asks and the shortest the torque limit allows [s]")
    target_rise_time: float = Field(0.04, gt=0, description="10-90 % rise the shaped move aims at [s]")
    torque_margin: float = Field(0.8, gt=0, le=1, description="Fraction of the limit the feedforward may use [-]")
    bandwidth: float = Field(10.0, gt=0, description="Natural frequency of the motor-angle loop at the toggle [Hz]")
    damping_ratio: float = Field(0.6, gt=0, description="Damping ratio of the motor-angle loop [-]")
    derivative_filter: float = Field(600.0, gt=0, description="Filter coefficient N of the rate estimates [1/s]")
    coupler_gain: float = Field(3.0, ge=0, description="Gain on the coupler angle's error from theta2(q_ref) [N m/rad]")
    coupler_damping: float = Field(0.2, ge=0, description="Gain on the coupler rate's error [N m s/rad]")
    lead_ratio: float = Field(5.0, ge=1, description="Lead network (tau s + 1)/(tau/ratio s + 1) on the feedback, "
                                                     "tau the command filter's time constant; 1: none [-]")
    coupler_span: Optional[float] = Field(
        0.3, gt=0, description="Gain scheduling of the coupler feedback on the shaped reference q_ref: its two gains "
                                "times 1/(1 + (q_ref/span)^2), full at the toggle (where it holds the four-bar) and "
                                "fading away from it; None: the same gains everywhere [rad]")
    inertia_schedule: bool = Field(
        True, description="Scale the motor loop's Kp and Kd with the inertia the motor sees along the shaped "
                           "reference, J_toggle + (1 - w)(J(q_ref) + J_rotor - J_toggle), w the coupler schedule, so "
                           "that its natural frequency is the bandwidth at every pose, not only at the toggle [-]")
    toggle_bandwidth: Optional[float] = Field(
        None, gt=0, description="With inertia_schedule: the motor loop's natural frequency at the toggle, where its "
                                "inertia is least and the delay margin smallest (bandwidth away from it, blended by "
                                "the same schedule); None: bandwidth [Hz]")
    inertia_span: Optional[float] = Field(
        None, gt=0, description="The inertia schedule's own w = 1/(1 + (q_ref/span)^2); None: the coupler schedule's "
                                "(coupler_span) [rad]")
    toggle_move_time: float | None = Field(
        None, gt=0, description="Duration of a shaped move that ends at the toggle (q = 0, where the schedules are "
                                "centred: the return), if longer than the other moves'; it arrives there slower, "
                                "so a weak, lagging actuator does not carry the four-bar past its branch point; "
                                "None: the same as every move [s]")
    integral_rate: float = Field(
        0.0, ge=0, description="Integral action in the holds: the PD feedback (motor and coupler angle errors) "
                               "integrated at this rate, its zero w_i in (1 + w_i/s); reset at each move's start and "
                               "held at zero during the move; 0: none [1/s]")
    integral_limit: float = Field(
        1.0, gt=0, description="Anti-windup: the integral torque is clamped to +-this, and does not grow while the "
                               "command is at the torque limit in its direction [N m]")
    integral_band: float | None = Field(
        None, gt=0, description="The integral grows only while the motor angle is within this of the shaped "
                                "reference (the transient after a move is the PD's, not the integrator's); outside "
                                "it the integral holds its value; None: always in the holds [rad]")
    integral_fade: bool = Field(
        False, description="Integrate the PD error in the share 1 - the coupler schedule's weight: not at the toggle, "
                           "where a zero error is the branch point itself (the held-motor trim every loop is unstable "
                           "at), nearly all of it away from it [-]")
    observer_bandwidth: float | None = Field(
        None, gt=0, description="A disturbance observer: the torque the nominal rigid model does not explain (a "
                                "torque-constant error, a payload, an inertia error), estimated through the binomial "
                                "low-pass w^3/(s + w)^3 of this bandwidth and subtracted from the command; None: none [Hz]")
    gain_window: tuple[float, float] | None = Field(
        (0.1, 0.9), description="Estimate the loop gain (the plant's acceleration per the rigid model's: torque constant x "
                          "model/true inertia) by least squares over this part of the first move, [start, end] as "
                          "shares of its duration, and from its end on divide the feedforward and the feedback by it "
                          "(frozen; control.gain_estimate); None: none [-]")
    gain_feedback: bool = Field(
        True, description="With gain_window: divide the feedback by the estimate too (the loop gain kept nominal); "
                          "False: the feedforward only [-]")
    gain_fade: bool = Field(
        True, description="With gain_window: apply the estimate in the share 1 - the inertia schedule's weight, none "
                           "at the toggle, where the motor sees mostly the rotor and a first-move estimate mostly the "
                           "mechanism [-]")
    gain_range: tuple[float, float] = Field(
        (0.55, 2.2), description="The loop-gain estimate is clipped to [low, high], and the run's message says so "
                                 "(default: what the thesis's uncertainty set spans at the toggle, 0.8/1.46 to "
                                 "1.2/0.54). A first move well under the thesis's 1.57 rad fits badly (torques the "
                                 "rigid model lacks dominate it: on the nominal plant 0.88 at 0.5 rad, 0.50 at 0.2 "
                                 "rad); set gain_window to None there [-]")
    observer_fade: bool = Field(
        False, description="Cancel the disturbance estimate in the share 1 - the coupler schedule's weight: none at the "
                           "toggle, nearly all away from it [-]")

    @field_validator("gain_window")
    @classmethod
    def _gain_window(cls, value):
        if value is not None and not (0 <= value[0] < value[1] <= 1):
            raise ValueError(f"must be 0 <= start < end <= 1 (shares of the first move), got [{value[0]}, {value[1]}]")
        return value

    @field_validator("gain_range")
    @classmethod
    def _gain_range(cls, value: tuple[float, float]) -> tuple[float, float]:
        low, high = value
        if not (0 < low <= 1 <= high and math.isfinite(high)):
            raise ValueError(f"must be 0 < low <= 1 <= high (finite), got [{low}, {high}]")
        return value


ControllerSpec = Annotated[Union[PDLQRController, PDController, DesignedController], Field(discriminator="type")]


def _thesis_controllers() -> tuple:
    return (PDController(name="pd_actuator", feedback="actuator"),
            PDController(name="pd_coupler", feedback="coupler"),
            PDLQRController(name="pd_lqr", feedback="coupler"),
            PDLQRController(name="pd_lqr_literal", feedback="coupler", form="literal"),
            DesignedController(name="designed"))


GENERIC_CONTROL_FIELDS = ("joint", "sensor", "branch_joint")  # Control's fields only a generic study gives

FACTOR_PREFIX = "x"  # a plant field given as "x0.7" is the nominal value times 0.7


def parse_factor(value: object) -> float | None:
    """The factor of a "x<number>" plant value (e.g. "x0.7" -> 0.7), or None for a plain value."""
    if isinstance(value, str) and value.strip().lower().startswith(FACTOR_PREFIX):
        try:
            return float(value.strip()[1:])
        except ValueError:
            raise ValueError(f"{value!r} is neither a value nor a factor x<number> (e.g. x0.7)") from None
    return None


class Payload(_Model):
    """A point mass carried by a link of the plant (as the pins' masses are: on the link's centre line)."""

    link: str = Field(..., description="Link that carries it: a, b, c, r or r1 on the six-bar, one of the "
                                       "mechanism's links on a generic study [-]")
    at: float = Field(0.5, ge=0, le=1, description="Where along the link's centre line, a fraction of its length "
                                                   "from its first end (b: from joint A; r, r1: from the motor "
                                                   "side; a, c: from the ground) [-]")
    mass: float = Field(..., gt=0, description="Mass of the payload [kg]")


class Disturbance(_Model):
    """A force step on a link of the plant during a hold (the controllers know nothing of it): a force, or a
    payload's weight m g under the study's gravity (its inertia not added)."""

    at: float = Field(..., gt=0, description="Time the force steps on, inside a hold after the first step [s]")
    link: str = Field(..., description="Link it acts on: a, b, c, r or r1 on the six-bar, one of the mechanism's "
                                       "links on a generic study [-]")
    position: float = Field(0.5, ge=0, le=1, description="Where along the link's centre line, a fraction of its "
                                                         "length from its first end (as Payload.at) [-]")
    force: Optional[tuple[float, float]] = Field(None, description="Force, global x and y (y up) [N]")
    mass: Optional[float] = Field(None, gt=0, description="A payload whose weight is the force [kg]")

    @model_validator(mode="after")
    def _one(self) -> "Disturbance":
        if (self.force is None) == (self.mass is None):
            raise ValueError("give exactly one of force or mass")
        if self.force is not None and not all(math.isfinite(f) for f in self.force):
            raise ValueError(f"force must be finite numbers; got {self.force}")
        return self


class PlantPerturbation(_Model):
    """How the plant differs from the model the controllers are designed on (feedforward, gravity tables,
    gains and the PD-LQR design always come from the nominal study). Default: none."""

    fields: dict[str, Union[float, str, bool]] = Field(
        default_factory=dict,
        description="Study fields changed on the plant only, the paths of --set (e.g. links.b.youngs_modulus), "
                    "each a value in the field's unit or a factor 'x<number>' on the nominal value [field's unit]")
    payloads: tuple[Payload, ...] = Field((), description="Point masses added on the plant's links (units per Payload)")
    measurement_delay: float = Field(
        0.0, ge=0, description="Pure delay of every measurement: the controller reads the value of that long ago, "
                               "interpolated linearly between the plant's samples (not rounded to a sample) [s]")
    computation_delay: bool = Field(
        False, description="One sample of computation delay: the command computed at a sample is applied from the "
                           "next sample on. Default False: applied at the sample it is computed (no delay) [-]")
    encoder_counts: Optional[int] = Field(
        None, ge=1, description="Counts per turn of the angle encoders: every angle measurement rounded to a "
                                "multiple of 2 pi / counts; None: no quantisation [-]")
    torque_constant_factor: float = Field(
        1.0, gt=0, description="Actual over nominal torque constant: the torque the plant receives is this times "
                               "the torque the actuator model (and the controller) computes [-]")

    @field_validator("fields")
    @classmethod
    def _factors(cls, value: dict) -> dict:
        for path, v in value.items():
            f = parse_factor(v)
            if f is not None and not (math.isfinite(f) and f > 0):
                raise ValueError(f"{path}: a factor must be a finite number above 0; got {v!r}")
        return value

    @property
    def perturbed(self) -> bool:
        return self != PlantPerturbation()


class Control(_Model):
    """The closed-loop study: reference steps, run length, actuator command, sensor noise, controllers."""

    steps: tuple[Step, ...] = Field(
        (Step(at=0.0, target=1.5707963), Step(at=1.0, target=0.0)),
        description="Reference steps of the motor angle, from the home pose q = 0 (units per Step)")
    duration: float = Field(2.0, gt=0, description="Simulated time [s]")
    command: Literal["torque", "voltage"] = Field(
        "torque", description="Actuator command: output torque (saturated at the motor limit) or armature "
                              "voltage (algebraic current, back-EMF, saturated at the supply voltage) [-]")
    command_filter: bool = Field(True, description="Apply the motor's first-order torque low-pass [-]")
    noise: float = Field(0.0, ge=0, description="Standard deviation of white noise on every angle measurement [rad]")
    seed: int = Field(0, description="Seed of the measurement noise [-]")
    controllers: tuple[ControllerSpec, ...] = Field(
        default_factory=_thesis_controllers, description="Controllers compared (units per controller kind)")
    plant: PlantPerturbation = Field(
        default_factory=PlantPerturbation,
        description="The plant's difference from the nominal study the controllers are built from "
                    "(units per PlantPerturbation); default: plant = model")
    disturbance: Optional[Disturbance] = Field(
        None, description="A force step on the plant during a hold; its recovery time per controller in the summary "
                          "(units per Disturbance); default: none")
    uncertainty: Optional[Uncertainty] = Field(
        None, description="Ranges of the plant's perturbations for `fbl control --uncertainty` (units per "
                          "Uncertainty); default: none")
    joint: Optional[SafeName] = Field(
        None, description="Generic study: the revolute joint the motor turns (its driver, if any, becomes a torque "
                          "input across it; one side must be ground); the steps' targets are its angle from the "
                          "build pose. None: the joint of the study's driver [-]")
    sensor: Optional[SafeName] = Field(
        None, description="Generic study: the sensor a PD with feedback 'coupler' and the designed controller's "
                          "second loop measure (e.g. a joint's angle, <joint>_angle), its reference read along "
                          "the joint's angle on the study's rigid version. None: the driven joint's own angle (the designed "
                          "controller's coupler_gain and coupler_damping must then be 0) [-]")
    branch_joint: Optional[SafeName] = Field(
        None, description="Generic study: the revolute joint whose angle the branch check compares, at the end of "
                          "each run, with the rigid version's at the final joint angle. None: no branch check [-]")

    @model_serializer(mode="wrap")
    def _dump(self, handler) -> dict:
        """No generic-study field (joint, sensor, branch_joint) in the dump when unset: study hashes as before."""
        data = handler(self)
        for key in GENERIC_CONTROL_FIELDS:
            if isinstance(data, dict) and data.get(key) is None:
                data.pop(key, None)
        return data

    @field_validator("steps", "controllers")
    @classmethod
    def _not_empty(cls, value: tuple, info: ValidationInfo) -> tuple:
        if not value:
            what = ("step (an empty list leaves nothing to track)" if info.field_name == "steps" else
                    "controller (leave `controllers:` out for the thesis's five)")
            raise ValueError(f"give at least one {what}")
        return value

    @model_validator(mode="after")
    def _check(self) -> "Control":
        names = [c.name for c in self.controllers]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"controller names must be unique; repeated: {', '.join(dup)}")
        times = [s.at for s in self.steps]
        if times != sorted(times) or any(t >= self.duration for t in times):
            raise ValueError("steps must be in time order and before the end of the run (duration)")
        for k, (start, s) in enumerate(zip((0.0, *(s.target for s in self.steps)), self.steps)):
            if s.target == start:  # step_metrics: nothing to rise or settle; the gain estimate: no first move
                raise ValueError(f"step {k + 1}'s target {s.target:g} rad is the angle it starts from (home 0, or "
                                 "the step before): a step of zero size leaves nothing to track")
        if self.plant.measurement_delay >= self.duration:
            raise ValueError(f"plant.measurement_delay {self.plant.measurement_delay:g} s is not shorter than "
                             f"the run (duration {self.duration:g} s)")
        d = self.disturbance
        if d is not None and not times[0] <= d.at < self.duration:
            raise ValueError(f"disturbance.at {d.at:g} s must be in the run (duration {self.duration:g} s) and at or "
                             f"after the first step ({times[0]:g} s)")
        u = self.uncertainty
        if u is not None and u.measurement_delay is not None and u.measurement_delay.high >= self.duration:
            raise ValueError(f"uncertainty.measurement_delay: {u.measurement_delay.high:g} s is not shorter than "
                             f"the run (duration {self.duration:g} s)")
        unknown = [n for n in (u.controllers if u is not None else ()) if n not in names]
        if unknown:
            raise ValueError(f"uncertainty.controllers: no controller named {', '.join(unknown)}; the study has "
                             f"{', '.join(names)}")
        for c in self.controllers:
            if c.sample_time is not None and c.sample_time > self.duration / 20:
                raise ValueError(f"controllers.{c.name}.sample_time {c.sample_time} s cannot resolve a "
                                 f"{self.duration} s run (at most duration/20)")
        return self
