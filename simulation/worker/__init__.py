"""The simulation worker: one process per training session, hosting one scene."""
