"""The robot model: descriptions (``robots/*.toml``) and the immutable :class:`RobotModel` they
load into (:mod:`.robot`), placements and end-effector state (:mod:`.kinematics`), batched
inverse dynamics and ZMP coefficients under time scaling (:mod:`.dynamics`)."""

from wmm_gym.model import urdf  # noqa: F401  (registers the reader of robot files naming a URDF)
from wmm_gym.model.robot import Body, Link, RobotModel, available_robots, load_robot

__all__ = ["Body", "Link", "RobotModel", "available_robots", "load_robot"]
