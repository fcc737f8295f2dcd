"""wmm-gym: Random-Profile trajectory planning of wheeled mobile manipulators.

Subpackages, in data-flow order (each imports only those before it):

- :mod:`wmm_gym.model`: robot descriptions, kinematics, dynamics (tau and ZMP coefficients
  under time scaling);
- :mod:`wmm_gym.geometry`: the collision test;
- :mod:`wmm_gym.tasks`: problems (files, validation), task sampling;
- :mod:`wmm_gym.rpa`: profiles, corridor, clipping (windows in T), the :class:`Evaluator`;
- :mod:`wmm_gym.envs`: the Gymnasium environments (``RPA-WMM-v0``, :data:`ENV_IDS`).

``import wmm_gym`` registers the environments; the evaluator is imported on first use, and
neither torch, matplotlib, stable-baselines3 nor dask is ever imported by it.
"""

from wmm_gym.envs.registration import ENV_IDS, register_envs
from wmm_gym.fields import FileFormatError
from wmm_gym.model import RobotModel, available_robots, load_robot
from wmm_gym.tasks import Problem, available_problems, load_problem

register_envs()  # Gymnasium ids (ENV_IDS), idempotent: see wmm_gym.envs.registration

__version__ = "0.1.0"

__all__ = [
    "ENV_IDS",
    "Evaluator",
    "FileFormatError",
    "Problem",
    "RobotModel",
    "available_problems",
    "available_robots",
    "load_problem",
    "load_robot",
    "__version__",
]


def __getattr__(name: str):
    if name == "Evaluator":  # lazy: the evaluator pulls in the whole fitness chain
        from wmm_gym.rpa.evaluator import Evaluator

        return Evaluator
    raise AttributeError(f"module 'wmm_gym' has no attribute {name!r}")
