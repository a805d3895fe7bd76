"""The interface of each FMU, declared once: name, type, causality, start, unit, description.

A variable's value reference is its position in its table (pythonfmu numbers variables in
registration order); ``tests/test_fmu_interface.py`` pins them, so reordering a table cannot
silently renumber an FMU. Standard library only: read by the FMUs and by the build.
"""

from __future__ import annotations

from typing import NamedTuple, Optional

from .. import constants as c

REAL, INTEGER, BOOLEAN = "Real", "Integer", "Boolean"
PARAMETER, INPUT, OUTPUT = "parameter", "input", "output"


class Var(NamedTuple):
    """One FMI variable. ``start`` is None for outputs (initial = calculated)."""

    name: str
    type: str
    causality: str
    start: object
    unit: Optional[str]
    description: str

    @property
    def variability(self) -> str:
        if self.causality == PARAMETER:
            return "fixed"
        return "continuous" if self.type == REAL else "discrete"


def P(name, start, unit, description, type_=REAL):
    return Var(name, type_, PARAMETER, start, unit, description)


def In(name, start, unit, description, type_=REAL):
    return Var(name, type_, INPUT, start, unit, description)


def Out(name, unit, description, type_=REAL):
    return Var(name, type_, OUTPUT, None, unit, description)


# Units: name -> SI base-unit exponents (FMI 2.0 BaseUnit attributes).
UNITS = {
    "s": {"s": 1},
    "1/s": {"s": -1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "A": {"A": 1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "rad/s3": {"rad": 1, "s": -3},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg.m2": {"kg": 1, "m": 2},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "V/(rad/s)": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "V/rad": {"kg": 1, "m": 2, "s": -3, "A": -1, "rad": -1},
}

_MEASUREMENT_INPUTS = (
    In("y", 0.0, "rad/s", "measured speed (ignored when y_valid is false)"),
    In("r", 0.0, "rad/s", "speed reference (EMC: set-point of its reference dynamics; PI: set-point)"),
    In("y_valid", True, None, "false when the measurement packet was lost", BOOLEAN),
)

EMC_CONTROLLER = (
    *_MEASUREMENT_INPUTS,
    Out("u", "V", "command to hold until the next sample (saturated)"),
    Out("u_bar", "V", "feed-forward command of the reference dynamics"),
    Out("u_trk", "V", "tracking feedback command (PI on the tracking error)"),
    Out("u_d", "V", "disturbance-rejection command (subtracted)"),
    Out("y_m", "rad/s", "internal-model speed"),
    Out("e_m", "rad/s", "model error y - y_m used by the noise estimator (0 when lost)"),
    Out("y_bar", "rad/s", "reference trajectory"),
    Out("x_d1", "rad/s2", "disturbance state 1 (acceleration)"),
    Out("x_d2", "rad/s3", "disturbance state 2 (its drift)"),
    Out("interval", "s", "elapsed interval the current gains were computed for"),
    Out("saturated", None, "+1 / -1 when the command was clipped at +/- supply_v, else 0", INTEGER),
    Out("n_lost", None, "number of lost measurements so far", INTEGER),
    P("tau_m", c.TAU_M_S, "s", "mechanical time constant of the internal model (design value)"),
    P("k_v", c.K_V, "V/(rad/s)", "back-EMF constant of the internal model"),
    P("supply_v", c.SUPPLY_V, "V", "command limit"),
    P("mu_R", c.MU_R, "1/s", "reference-dynamics eigenvalue (continuous time, < 0)"),
    P("mu_K1", c.MU_K[0], "1/s", "tracking-feedback eigenvalue 1 (< 0)"),
    P("mu_K2", c.MU_K[1], "1/s", "tracking-feedback eigenvalue 2 (< 0)"),
    P("mu_N1", c.MU_N[0], "1/s", "noise-estimator eigenvalue 1 (< 0)"),
    P("mu_N2", c.MU_N[1], "1/s", "noise-estimator eigenvalue 2 (< 0)"),
    P("mu_N3", c.MU_N[2], "1/s", "noise-estimator eigenvalue 3 (< 0)"),
    P("exact_discretization", False, None, "true: exact ZOH internal model; false: forward Euler (paper)",
      BOOLEAN),
    P("disturbance_rejection", True, None, "subtract u_d = M x_d from the command", BOOLEAN),
    P("ts_initial", 0.02, "s", "interval assumed for the gains of the first command"),
)

PI_CONTROLLER = (
    *_MEASUREMENT_INPUTS,
    Out("u", "V", "command to hold until the next sample (saturated)"),
    Out("u_trk", "V", "PI action before saturation (= u_p + u_i)"),
    Out("u_p", "V", "proportional action"),
    Out("u_i", "V", "integral action"),
    Out("e", "rad/s", "error r - y (last received y when lost)"),
    Out("n_lost", None, "number of lost measurements so far", INTEGER),
    P("Kp", c.PI_KP, "V/(rad/s)", "proportional gain"),
    P("Ki", c.PI_KI, "V/rad", "integral gain"),
    P("supply_v", c.SUPPLY_V, "V", "command limit"),
)


def _motor_parameters(prefix="", seed=0):
    return (
        P(f"{prefix}tau_m", c.TAU_M_S, "s", "mechanical time constant"),
        P(f"{prefix}tau_a", c.TAU_A_S, "s", "armature (electrical) time constant"),
        P(f"{prefix}k_v", c.K_V, "V/(rad/s)", "back-EMF (= torque) constant"),
        P(f"{prefix}inertia", c.INERTIA_KGM2, "kg.m2", "inertia at the shaft"),
        P(f"{prefix}supply_v", c.SUPPLY_V, "V", "supply voltage limit"),
        P(f"{prefix}coulomb_friction", 0.0, "N.m", "Coulomb friction torque (0: none)"),
        P(f"{prefix}counts_per_rev", c.ENCODER_COUNTS_PER_REV, None, "encoder counts per revolution",
          INTEGER),
        P(f"{prefix}noise_std", 0.0, "rad/s", "standard deviation of the speed-measurement noise"),
        P(f"{prefix}seed", seed, None, "seed of the measurement noise", INTEGER),
    )


DC_MOTOR = (
    In("V", 0.0, "V", "armature voltage, held over the step (clipped to supply_v)"),
    In("load_torque", 0.0, "N.m", "load torque opposing positive speed"),
    In("sample", True, None, "read the encoder at the end of this step (false: hold omega_meas)",
       BOOLEAN),
    Out("omega", "rad/s", "true speed"),
    Out("omega_meas", "rad/s", "encoder speed: counts since the previous sample over its interval"),
    Out("theta", "rad", "shaft angle"),
    Out("current", "A", "armature current"),
    Out("voltage", "V", "voltage applied after saturation"),
    Out("counts", None, "encoder count", INTEGER),
    *_motor_parameters(),
    P("omega0", 0.0, "rad/s", "initial speed"),
    P("theta0", 0.0, "rad", "initial angle"),
)

DIFF_DRIVE_ROBOT = (
    In("V_left", 0.0, "V", "left motor voltage"),
    In("V_right", 0.0, "V", "right motor voltage"),
    In("load_left", 0.0, "N.m", "left wheel load torque"),
    In("load_right", 0.0, "N.m", "right wheel load torque"),
    In("sample", True, None, "read the encoders at the end of this step", BOOLEAN),
    Out("omega_left", "rad/s", "left wheel speed"),
    Out("omega_right", "rad/s", "right wheel speed"),
    Out("omega_left_meas", "rad/s", "left encoder speed"),
    Out("omega_right_meas", "rad/s", "right encoder speed"),
    Out("x", "m", "position x"),
    Out("y", "m", "position y"),
    Out("theta", "rad", "heading"),
    Out("v", "m/s", "linear speed"),
    Out("yaw_rate", "rad/s", "angular speed"),
    P("wheel_radius", c.WHEEL_RADIUS_M, "m", "wheel radius"),
    P("track", c.TRACK_M, "m", "distance between the wheels"),
    P("substep", 0.001, "s", "longest kinematics sub-step"),
    P("x0", 0.0, "m", "initial x"),
    P("y0", 0.0, "m", "initial y"),
    P("theta0", 0.0, "rad", "initial heading"),
    *_motor_parameters("left.", seed=1),
    *_motor_parameters("right.", seed=2),
)

DESCRIPTIONS = {
    "EMCController": ("Embedded Model Control of one DC motor, gains re-scheduled from the elapsed"
                      " sampling interval; sample-and-hold command"),
    "PIController": "PI baseline with fixed gains over the real elapsed interval; sample-and-hold",
    "DCMotor": "DC motor (armature + mechanics), exact over any step; friction, load, encoder",
    "DiffDriveRobot": "Differential-drive robot: two DC motors and unicycle kinematics",
}

INTERFACES = {
    "EMCController": EMC_CONTROLLER,
    "PIController": PI_CONTROLLER,
    "DCMotor": DC_MOTOR,
    "DiffDriveRobot": DIFF_DRIVE_ROBOT,
}
