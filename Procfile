manager: python -m instance_manager
geometry: python -m geometry_service
gateway: python -m fieldbus_gateway
