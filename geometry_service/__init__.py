"""The geometry service: printability, tool paths, booleans, SDF, measures and export.

The library (:mod:`geometry_service.lib`) is pure functions over numpy arrays and manifold3d solids, imported
in-process by the simulation worker; the FastAPI app (:mod:`geometry_service.main`) exposes the same functions.
"""

__version__ = "0.1.0"
