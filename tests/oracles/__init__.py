"""Independent oracles for the tests (Pinocchio models built from a RobotModel)."""
