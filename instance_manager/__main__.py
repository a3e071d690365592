"""``python -m instance_manager`` serves the instance manager."""

from instance_manager.main import main

main()
