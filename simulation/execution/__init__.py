"""The execution phase (paper 2.1.2, 3.1.6, 3.2.3): a planned joint trajectory runs on a robot backend.

* :mod:`simulation.execution.robot`: the :class:`~simulation.execution.robot.RobotBackend` protocol every backend
  follows (``sim`` today; ``ros`` and ``rtde`` plug in behind the same calls) and its
  :class:`~simulation.execution.robot.ExecutionResult`.
* :mod:`simulation.execution.safety`: the checks on every way point before any motion (joint limits, joint speeds
  for the timing, the cell's safety planes and table as workspace limits for every link frame and the TCP).
* :mod:`simulation.execution.sim`: the ``sim`` backend, a pybullet cell that moves the arm along the trajectory at
  a fixed control period, stops at the first colliding state and renders as it goes.
"""
