"""wmm-gym: Random-Profile trajectory planning of wheeled mobile manipulators.

Layers, in data-flow order: ``robots`` (models) -> ``kinematics`` -> ``dynamics``
(tau and ZMP coefficients under time scaling) -> ``problems`` -> ``profiles`` (x -> q(xi))
-> ``collision`` -> ``clipping`` (windows in T, cost) -> ``evaluator`` -> ``env`` (Gymnasium).
"""

from wmm_gym._fields import FileFormatError
from wmm_gym.registration import ENV_IDS, register_envs
from wmm_gym.robots import RobotModel, available_robots, load_robot

register_envs()  # Gymnasium ids (ENV_IDS), idempotent: see wmm_gym.registration

__version__ = "0.1.0"

__all__ = [
    "ENV_IDS",
    "FileFormatError",
    "RobotModel",
    "available_robots",
    "load_robot",
    "__version__",
]
