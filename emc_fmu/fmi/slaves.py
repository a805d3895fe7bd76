"""The four FMUs: thin maps from FMI variables onto the plain models of :mod:`emc_fmu`."""

from __future__ import annotations

from ..discretize import EULER, EXACT
from ..emc import EMCController, EMCParams
from ..errors import ParameterError
from ..motor import DCMotor, MotorParams
from ..pi import PIController, PIParams
from ..robot import DiffDriveRobot, RobotParams
from .base import ModelSlave
from .interface import DC_MOTOR, DESCRIPTIONS, DIFF_DRIVE_ROBOT, EMC_CONTROLLER, PI_CONTROLLER


class EMCControllerSlave(ModelSlave):
    description = DESCRIPTIONS["EMCController"]
    INTERFACE = EMC_CONTROLLER
    OUTPUTS = {name: name for name in ("u", "u_bar", "u_trk", "u_d", "y_m", "e_m", "y_bar", "x_d1",
                                       "x_d2", "saturated", "n_lost")}
    OUTPUTS["interval"] = "interval_s"

    def build_model(self, p):
        return EMCController(EMCParams(
            tau_m_s=p["tau_m"], k_v=p["k_v"], supply_v=p["supply_v"], mu_r=p["mu_R"],
            mu_k=(p["mu_K1"], p["mu_K2"]), mu_n=(p["mu_N1"], p["mu_N2"], p["mu_N3"]),
            discretization=EXACT if p["exact_discretization"] else EULER,
            disturbance_rejection=p["disturbance_rejection"], ts_initial_s=p["ts_initial"]))

    def advance(self, t, h, i):
        # causal: the command for [t, t + h) uses t and the past, never h
        self.model.update(t, i["y"], i["r"], i["y_valid"])


class PIControllerSlave(ModelSlave):
    description = DESCRIPTIONS["PIController"]
    INTERFACE = PI_CONTROLLER
    OUTPUTS = {name: name for name in ("u", "u_trk", "u_p", "u_i", "e", "n_lost")}

    def build_model(self, p):
        return PIController(PIParams(kp=p["Kp"], ki=p["Ki"], supply_v=p["supply_v"]))

    def advance(self, t, h, i):
        self.model.update(t, i["y"], i["r"], i["y_valid"])


def motor_params(p, prefix=""):
    """MotorParams from the FMU's parameters ``<prefix>tau_m`` ...; an error names the
    parameter with its prefix (``left.tau_m = -0.1: ...``), as the FMU calls it."""
    try:
        return MotorParams(
            tau_m_s=p[prefix + "tau_m"], tau_a_s=p[prefix + "tau_a"], k_v=p[prefix + "k_v"],
            inertia_kgm2=p[prefix + "inertia"], supply_v=p[prefix + "supply_v"],
            coulomb_nm=p[prefix + "coulomb_friction"], counts_per_rev=p[prefix + "counts_per_rev"],
            noise_std_rad_s=p[prefix + "noise_std"], seed=p[prefix + "seed"])
    except ParameterError as exc:
        raise ParameterError(f"{prefix}{exc}") from None


class DCMotorSlave(ModelSlave):
    description = DESCRIPTIONS["DCMotor"]
    INTERFACE = DC_MOTOR
    OUTPUTS = {name: name for name in ("omega", "omega_meas", "theta", "current", "voltage", "counts")}

    def build_model(self, p):
        return DCMotor(motor_params(p), omega0=p["omega0"], theta0=p["theta0"])

    def advance(self, t, h, i):
        self.model.step(h, i["V"], i["load_torque"], sample=i["sample"])


class DiffDriveRobotSlave(ModelSlave):
    description = DESCRIPTIONS["DiffDriveRobot"]
    INTERFACE = DIFF_DRIVE_ROBOT
    OUTPUTS = {name: name for name in ("omega_left", "omega_right", "omega_left_meas",
                                       "omega_right_meas", "x", "y", "theta", "v", "yaw_rate")}

    def build_model(self, p):
        params = RobotParams(wheel_radius_m=p["wheel_radius"], track_m=p["track"],
                             left=motor_params(p, "left."), right=motor_params(p, "right."),
                             substep_s=p["substep"])
        return DiffDriveRobot(params, x0=p["x0"], y0=p["y0"], theta0=p["theta0"])

    def advance(self, t, h, i):
        self.model.step(h, i["V_left"], i["V_right"], i["load_left"], i["load_right"],
                        sample=i["sample"])


SLAVES = {
    "EMCController": EMCControllerSlave,
    "PIController": PIControllerSlave,
    "DCMotor": DCMotorSlave,
    "DiffDriveRobot": DiffDriveRobotSlave,
}
