"""The deepbuilder service kit: what every service shares, and the simulation worker.

The kit imports no service package (``instance_manager``, ``geometry_service``,
``fieldbus_gateway``); services import the kit.
"""
