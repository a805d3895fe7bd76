"""Everything that runs inside the FMUs: the EMC and PI controllers, the DC motor and the
differential-drive robot as plain Python models (standard library only, relative imports only,
so that the package can be bundled into an FMU under a build-unique name)."""

from .discretize import EULER, EXACT
from .emc import EMCController, EMCParams
from .errors import InputError, ModelError, ParameterError, TimingError
from .motor import DCMotor, MotorParams
from .pi import PIController, PIParams
from .robot import DiffDriveRobot, RobotParams

__version__ = "0.1.0"

__all__ = [
    "EULER", "EXACT", "EMCController", "EMCParams", "PIController", "PIParams", "DCMotor",
    "MotorParams", "DiffDriveRobot", "RobotParams", "ModelError", "ParameterError",
    "InputError", "TimingError", "__version__",
]
