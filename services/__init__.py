"""The deepbuilder service kit: what every service and the simulation share, including the worker protocol.

The kit imports no service package (``instance_manager``, ``geometry_service``, ``fieldbus_gateway``), not the
simulation (``simulation``) and not ``agent``; services and the simulation import the kit.
"""
