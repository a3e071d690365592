"""The instance manager: starts, watches and ends one simulation worker per training session."""
