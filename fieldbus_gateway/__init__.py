"""Fieldbus gateway: PLC variables over REST and WebSocket (sim, ADS, Modbus TCP, OPC UA drivers)."""

__version__ = "0.1.0"
