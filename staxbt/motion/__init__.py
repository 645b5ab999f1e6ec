"""Motion: an action becomes a timed, checked trajectory of the Fetch arm and its bluction tool.

- :mod:`~staxbt.motion.tool` — the bluction tool: TCP frame, blades, working orientation;
- :mod:`~staxbt.motion.path` — an action as named straight TCP segments (push, suction);
- :mod:`~staxbt.motion.timing` — ruckig time-parameterisation of segments and joint moves;
- :mod:`~staxbt.motion.kinematics` — :class:`FetchArm`: the URDF in SAPIEN, FK, limited IK,
  base placement, home;
- :mod:`~staxbt.motion.collision` — the shelf as boxes and the links against it;
- :mod:`~staxbt.motion.planner` — :func:`plan` (a MotionPlan or a KinematicFailure) and
  :func:`reset_plan`;
- :mod:`~staxbt.motion.reach` — the reachability study behind the default placement.

This layer imports only :mod:`staxbt.config` and :mod:`staxbt.world`. The robot model lives in
``assets/fetch/``.
"""
