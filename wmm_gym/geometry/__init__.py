"""Geometry of the robot among obstacles.

:mod:`.collision` the batched, exact collision test (:class:`~.collision.CollisionModel` and
its function API), built from :mod:`.shapes`, :mod:`.distances`, :mod:`.chain`, :mod:`.bodies`
and :mod:`.motion`; :mod:`.polygons` the validation of the polygons read from robot and problem
files (:func:`~.polygons.check_polygon`).
"""
