"""Fleet operations: watch a team fly its plan, and re-plan it in flight.

The layer on top of the pipeline (``DESIGN.md``, "Operations are their own layer"): it reads
plan directories, talks MAVLink to the vehicles through :mod:`gcs_planner.mavlink`, and plans
again with the pipeline's own pieces; nothing below it knows it exists.

* :mod:`~gcs_planner.fleet.plandir`: a plan directory as operations read it (missions, the
  task each waypoint visits, the lineage of re-plans, ``progress.json``).
* :mod:`~gcs_planner.fleet.telemetry`: what each vehicle last said (HEARTBEAT,
  GLOBAL_POSITION_INT, MISSION_CURRENT, MISSION_ITEM_REACHED, SYS_STATUS, ...).
* :mod:`~gcs_planner.fleet.monitor`: ``gcs-planner monitor`` (live lines, events,
  ``progress.json``; lost, stuck, off-route, battery and separation alarms).
* :mod:`~gcs_planner.fleet.replan`: ``gcs-planner replan`` (drop vehicles, add or cancel
  tasks, re-allocate what is left from where the vehicles are, check, upload).
"""
