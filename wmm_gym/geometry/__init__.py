"""Geometry of the robot among obstacles: the batched, exact collision test (:mod:`.collision`)."""
