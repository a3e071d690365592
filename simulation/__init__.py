"""The deepbuilder simulation: the worker runtime and its scenes (``worker/``), the pybullet pieces (``sim/``) and
the planners (``planning/``).

It imports the kit (``services``) and may use ``geometry_service.lib``; it imports no other service package
(``instance_manager``, ``fieldbus_gateway``, ``geometry_service``'s API) and not ``agent``.
"""
