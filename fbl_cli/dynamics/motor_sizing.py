"""Motor sizing from inverse dynamics: the torque, speed, current and voltage the geared motor needs.

Output side (after the gearbox), from an inverse-dynamics run: the mechanism's torque T, the
output rate w and acceleration a. The rotor adds its reflected inertia and damping,
J N^2 a + B N^2 w, at the output. The motor shaft torque is T_out / (N eta): gear losses are
charged in both power directions and on the rotor's own torque too (conservative; exact for
eta = 1). Current I = T_shaft / Kt, voltage V = R I + Ke N w: the armature inductance is
left out (La/Ra = 12 us, far below the motion's time scales) and the back-EMF is always
counted (``Motor.back_emf`` only switches it in the closed-loop motor model).

Hard limits, which make a configuration infeasible: peak torque above ``torque_limit`` read
where ``torque_limit_at`` says, motor speed above ``max_speed``, voltage above
``supply_voltage``. An RMS shaft torque above ``continuous_torque`` is a warning: it is a
thermal rating whose verdict depends on the duty cycle, which a study does not state (the
RMS here is over the reference as given, holds included, as if it repeated back to back).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from typing import TYPE_CHECKING

from fbl_cli.schema import Motor
from fbl_cli.dynamics.metrics import peak, rms

if TYPE_CHECKING:  # the model's modules load with a run to size, not with the columns (a resumed sweep)
    from fbl_cli.mechanism.motion import Reference

# sweep summary columns of motor_sizing_metrics, in order
MOTOR_COLUMNS: tuple[str, ...] = (
    "peak_torque_with_rotor [N m]", "peak_motor_torque [N m]", "peak_motor_speed [rad/s]", "peak_current [A]",
    "peak_voltage [V]", "rms_motor_torque [N m]", "continuous_torque_ratio [-]",
    "torque_over_limit_output_reading [N m]", "torque_over_limit_shaft_reading [N m]", "feasible [-]",
    "infeasible_reason [-]")


def output_torque_with_rotor(torque: np.ndarray, rate: np.ndarray, accel: np.ndarray, motor: Motor) -> np.ndarray:
    """Torque at the output [N m] with the rotor: T + J N^2 a + B N^2 w."""
    return (np.asarray(torque, float) + motor.reflected_inertia() * np.asarray(accel, float)
            + motor.reflected_damping() * np.asarray(rate, float))


def shaft_torque(output_torque: np.ndarray, motor: Motor) -> np.ndarray:
    """Motor shaft torque [N m] for an output torque: T_out / (N eta)."""
    return np.asarray(output_torque, float) / (motor.gear_ratio * motor.gear_efficiency)


def motor_speed(rate: np.ndarray, motor: Motor) -> np.ndarray:
    """Rotor speed [rad/s] for an output rate: N w (signed)."""
    return motor.gear_ratio * np.asarray(rate, float)


def armature_current(shaft: np.ndarray, motor: Motor) -> np.ndarray:
    """Armature current [A] for a shaft torque: T_shaft / Kt."""
    return np.asarray(shaft, float) / motor.torque_constant


def armature_voltage(current: np.ndarray, speed: np.ndarray, motor: Motor) -> np.ndarray:
    """Armature voltage [V]: R I + Ke w_rotor (inductance neglected)."""
    return motor.resistance * np.asarray(current, float) + motor.back_emf_constant() * np.asarray(speed, float)


@dataclass
class MotorSizing:
    """What the motor must deliver over one run, against its ratings.

    Time series (``to_frame``) and peaks; ``feasible`` is False when a hard limit is broken,
    ``reasons`` says which, ``warnings`` holds the continuous-rating overload. ``success`` is
    False (and ``feasible`` None) when the inputs were not finite.
    """

    success: bool
    message: str
    motor: Motor
    time: np.ndarray
    output_torque: np.ndarray  # with the rotor, at the output [N m]
    shaft_torque: np.ndarray  # [N m]
    speed: np.ndarray  # rotor [rad/s]
    current: np.ndarray  # [A]
    voltage: np.ndarray  # [V]
    feasible: bool | None
    reasons: tuple[str, ...]
    warnings: tuple[str, ...]

    @property
    def peak_torque_with_rotor(self) -> float:
        return peak(self.output_torque)

    @property
    def rms_motor_torque(self) -> float:
        return rms(self.time, self.shaft_torque)

    def over_limit(self, reading: str) -> float:
        """How far the peak output torque (rotor included) exceeds the output limit under a reading [N m]."""
        return max(0.0, self.peak_torque_with_rotor - self.motor.output_torque_limit(reading))

    def reasons_under(self, reading: str) -> tuple[str, ...]:
        """The hard limits broken if ``torque_limit`` were read at ``reading`` ('motor_shaft' or 'output')."""
        return tuple(_limit_checks(self.motor.model_copy(update={"torque_limit_at": reading}),
                                   self.peak_torque_with_rotor, peak(self.speed),
                                   peak(self.voltage)))

    def to_frame(self) -> pd.DataFrame:
        return pd.DataFrame({"time [s]": self.time, "output_torque_with_rotor [N m]": self.output_torque,
                             "motor_torque [N m]": self.shaft_torque, "motor_speed [rad/s]": self.speed,
                             "current [A]": self.current, "voltage [V]": self.voltage})

    def metrics(self) -> dict[str, float | str]:
        """The MOTOR_COLUMNS values; feasible is 1/0 (nan, with the reason, if it could not be computed)."""
        if not self.success:
            return {**{c: math.nan for c in MOTOR_COLUMNS[:-1]}, "infeasible_reason [-]": self.message}
        return {"peak_torque_with_rotor [N m]": self.peak_torque_with_rotor,
                "peak_motor_torque [N m]": peak(self.shaft_torque), "peak_motor_speed [rad/s]": peak(self.speed),
                "peak_current [A]": peak(self.current), "peak_voltage [V]": peak(self.voltage),
                "rms_motor_torque [N m]": self.rms_motor_torque,
                "continuous_torque_ratio [-]": self.rms_motor_torque / self.motor.continuous_torque,
                "torque_over_limit_output_reading [N m]": self.over_limit("output"),
                "torque_over_limit_shaft_reading [N m]": self.over_limit("motor_shaft"),
                "feasible [-]": 1.0 if self.feasible else 0.0, "infeasible_reason [-]": "; ".join(self.reasons)}


def _limit_checks(motor: Motor, peak_out: float, peak_speed: float, peak_volt: float) -> list[str]:
    """The hard limits broken, one phrase each."""
    reasons = []
    limit = motor.output_torque_limit()
    if peak_out > limit:
        where = ("torque_limit read at the output" if motor.torque_limit_at == "output" else
                 f"{motor.torque_limit:.4g} N m at the motor shaft x {motor.gear_ratio:g} x {motor.gear_efficiency:g}")
        reasons.append(f"peak torque {peak_out:.4g} N m > limit {limit:.4g} N m at the output ({where})")
    if peak_speed > motor.max_speed:
        reasons.append(f"motor speed {peak_speed:.4g} rad/s > max {motor.max_speed:.4g} rad/s")
    if peak_volt > motor.supply_voltage:
        reasons.append(f"voltage {peak_volt:.4g} V > supply {motor.supply_voltage:.4g} V")
    return reasons


def size_motor(t: np.ndarray, torque: np.ndarray, rate: np.ndarray, accel: np.ndarray, motor: Motor) -> MotorSizing:
    """Size the motor for output torque ``torque``, rate ``rate`` and acceleration ``accel`` sampled at ``t``."""
    t = np.asarray(t, float)
    out = output_torque_with_rotor(torque, rate, accel, motor)
    shaft = shaft_torque(out, motor)
    speed = motor_speed(rate, motor)
    current = armature_current(shaft, motor)
    volt = armature_voltage(current, speed, motor)
    if not (np.all(np.isfinite(out)) and np.all(np.isfinite(volt))):
        return MotorSizing(False, "motor sizing could not be computed: non-finite torque or rate", motor, t, out,
                           shaft, speed, current, volt, None, (), ())
    reasons = tuple(_limit_checks(motor, peak(out), peak(speed), peak(volt)))
    warnings = ()
    ratio = rms(t, shaft) / motor.continuous_torque
    if ratio > 1.0:
        warnings = (f"RMS motor torque {rms(t, shaft):.4g} N m > continuous rating {motor.continuous_torque:.4g} "
                    f"N m ({ratio:.3g} x) if the motion repeats back to back",)
    message = "feasible" if not reasons else "infeasible: " + "; ".join(reasons)
    return MotorSizing(True, message, motor, t, out, shaft, speed, current, volt, not reasons, reasons, warnings)


def size_motor_run(frame: pd.DataFrame, motor: Motor, reference: Reference) -> MotorSizing:
    """Motor sizing of an inverse-dynamics frame (``driving_torque``, ``motor_rate`` columns).

    The acceleration is the reference's: the driver holds the motor angle on it exactly, so no
    numerical differentiation of the rate is needed.
    """
    from fbl_cli.dynamics.inverse import column_values

    t = column_values(frame, "time")
    accel = reference.evaluate(t)[2]
    return size_motor(t, column_values(frame, "driving_torque"), column_values(frame, "motor_rate"), accel, motor)
