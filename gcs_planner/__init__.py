"""gcs-planner: terrain-aware mission planning for teams of UAVs.

The pipeline runs in one direction: mission file + DEM -> terrain -> configuration space ->
distance oracle -> planner -> stitched 3D waypoints -> QGroundControl files / MAVLink upload,
with pre-flight checks on what is written.  See ``docs/architecture.md``.
"""

__version__ = "0.1.0"
