"""Robot descriptions (TOML files beside this module) and the immutable model they load into."""

from wmm_gym.robots.model import Link, RobotModel, available_robots, load_robot

__all__ = ["Link", "RobotModel", "available_robots", "load_robot"]
