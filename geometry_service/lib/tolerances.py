"""Every tolerance and default of the geometry library, in one place (metres, radians, SI).

Change a number here, not in the functions that use it. The service's settings start from these
defaults; the worker may pass its own :class:`PrintParams`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Lengths below this are treated as zero (coincident points, planes, face membership).
LENGTH_EPS = 1e-7
#: A triangle whose area is below this (m^2) is degenerate and refused on input.
DEGENERATE_AREA = 1e-12
#: Volumes below this (m^3) count as empty (an intersection of touching solids).
VOLUME_EPS = 1e-10
#: Areas below this (m^2) count as empty.
AREA_EPS = 1e-8
#: A face of the intersection lies on the candidate's boundary when it is this close to it.
ON_CANDIDATE_FACE = 1e-6

#: Heights read by ray casts are rounded to this (m). A ray cast again from below an arm link it looked through
#: hits the same surface at a z that differs in the last bits (the hit is interpolated along a ray of another
#: length), so without rounding a print's height, and every later tool path, depended on where the arm happened
#: to stand (a dry run that checked poses first built another structure than the plan). 0.1 um is far below any
#: printing tolerance and far above the 1e-15 m of that noise.
RAY_HEIGHT_QUANTUM = 1e-7

#: Default candidate (segment) size x, y, z in the TCP frame. 90 mm: the original reward normalises height
#: gain by 90 mm and area gain by 8100 mm^2 (a 90 mm front face), so its segments were 90 mm cubes.
DEFAULT_SEGMENT_SIZE = (0.09, 0.09, 0.09)


@dataclass(frozen=True)
class PrintParams:
    """Parameters of printability and slicing. Defaults are the project's tolerances."""

    #: Largest nozzle tilt from vertical that still prints (the paper: 45 deg).
    max_tilt: float = math.radians(45.0)
    #: A state surface supports when its outward normal is within this angle of the build direction
    #: (the build direction is minus the TCP z axis, i.e. up when printing upright). Above ``max_tilt`` so that a
    #: flat top supports a nozzle tilted by any allowed angle; a side face (90 deg) never supports.
    support_angle: float = math.radians(50.0)
    #: A state surface inside the candidate that faces the nozzle's opposite (normal within this angle of
    #: minus the build direction) blocks the print: the state overhangs inside the candidate.
    blocking_angle: float = math.radians(30.0)
    #: Intersection volume below this fraction of the candidate volume is "too small".
    min_intersection_fraction: float = 0.002
    #: Supporting area below this fraction of the candidate's footprint (x * y) means "lateral".
    min_support_fraction: float = 0.05
    #: Blocking (downward-facing) area above this fraction of the footprint means "blocked".
    max_blocking_fraction: float = 0.02
    #: The printed segment widens over its support at this overhang angle from vertical (the "missing
    #: corners": what is printed stands on support, growing outwards by tan(angle) per unit of height).
    overhang_angle: float = math.radians(45.0)
    #: The blend reaches this far below the support surface, so that segment and state overlap for the union.
    embed_depth: float = 1e-3
    #: Printed segment volume below this fraction of the candidate volume: nothing to print ("blocked").
    min_segment_fraction: float = 0.01
    #: Slicing: layer height and bead (extrusion) width.
    layer_height: float = 0.003
    bead_width: float = 0.004
    #: After the last layer the nozzle leaves along the build direction to this far above the segment's top (not
    #: back through what it just printed to the action pose at the candidate's centre).
    retract_height: float = 0.01
    #: Feed rates (m/s) for the print time: extruding and travelling moves.
    feed_rate: float = 0.02
    travel_rate: float = 0.1


#: Largest tool path planned (layers x infill lines per layer, estimated before slicing): a tiny layer height or
#: bead width would otherwise make millions of moves.
MAX_PATH_LINES = 200_000


@dataclass(frozen=True)
class MeshLimits:
    """Limits on an input mesh (the service fills them from its settings)."""

    max_vertices: int = 200_000
    max_faces: int = 400_000
    #: metres; a robot cell is a few metres, and far larger numbers overflow the area and volume checks
    max_abs_coordinate: float = 1e4


#: Default SDF grid resolution per axis (case study B encodes a 64^3 SDF).
SDF_DEFAULT_SHAPE = (64, 64, 64)
#: Largest SDF grid the library computes (points).
SDF_MAX_POINTS = 128**3
#: SDF bounds beyond this (m) are refused: a robot cell is a few metres, and far larger extents overflow.
SDF_MAX_ABS_BOUND = 1e4
#: Width of the exact band of the mesh SDF, in voxels. Beyond it, closest points are propagated
#: from the band (closest-point transform). Chosen in bench/geometry_sdf.py.
SDF_BAND_VOXELS = 1.5
#: numpy fallback only: beyond the band, voxels nearer than this (voxels) take the exact distance to the
#: propagated triangle, farther ones the distance to the propagated closest point.
SDF_REFINE_VOXELS = 4.0
#: Height above the ground (z) below which the state touches the ground (for covered area).
GROUND_CONTACT = 1e-3
#: Rounds of the 8 octant sweeps that propagate closest triangles (native kernel).
SDF_SWEEP_ROUNDS = 1
#: The incremental SDF (lib/sdf_incremental.py) computes the SDF whole when a change drops more than this share of
#: its triangles: a new episode, a restored snapshot, a structure the deformation made the union rebuild (which cuts
#: its faces anew); above about 30 % the update costs what the sweeps do (bench/sdf_incremental.py, CPU time).
SDF_INCREMENTAL_MAX_SHARE = 0.3
#: ... and when more than this share of the voxels lost their triangle (segments the deformation moved: the updated
#: SDF then costs what the sweeps do, bench/sdf_incremental.py).
SDF_INCREMENTAL_MAX_RESET = 0.5
#: The truncated SDF (lib/sdf_incremental.py with a truncation) takes a triangle whose doubled area is at most this
#: times its longest edge squared (its height under 1e-9 of that edge) as its edges: Ericson's regions, which divide by
#: the area, put points near such a sliver at its plane's distance, 0.015 mm off in the printing scene's meshes.
SDF_SLIVER_TOL = 1e-9

# -- finite-element analysis of a structure (lib/fe.py)
#: Standard gravity (m/s^2): self-weight is density x this, along -z.
GRAVITY = 9.81
#: Default edge of the hexahedral voxels (m): half a 90 mm segment. bench/structure_fe.py (bench/RESULTS.md): the
#: 20-node bricks are within 2 % of Timoshenko's cantilever at this spacing, and a 30-segment state takes <= 100 ms of
#: one core; its thin connections need 0.03 for its largest displacement (within 1 % of 0.0225's, 44 % above this
#: spacing's), at about 5x the time.
FE_SPACING = 0.045
#: Finest voxel edge accepted (m).
FE_MIN_SPACING = 0.002
#: Most voxels (cells inside the solid) one analysis meshes: about 3 s of solving on one core.
FE_MAX_CELLS = 6000
#: Material within this (m) of the table plane rests on it (the grid's bottom is put on the plane).
FE_TABLE_CONTACT = 1e-3
#: A support box holds the grid points within this (m) of it.
FE_SUPPORT_TOL = 1e-6
#: A point load goes to the nearest grid point of the mesh, which must lie within this many voxel edges.
FE_LOAD_SNAP_VOXELS = 1.0
#: A contact patch carries tension when its largest normal stress exceeds this fraction of the structure's largest
#: von Mises stress (a floor above the noise of voxel-mean stresses; the stresses themselves are in the result).
FE_TENSION_FRACTION = 0.01
#: Sample points per axis in a voxel: a voxel holds material when one of them is inside the solid, and its stiffness
#: and weight scale with the share inside (a thin overlap between segments stays connected at a coarse spacing).
FE_SUBSAMPLES = 3
