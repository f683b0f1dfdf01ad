"""Worked examples of user controllers for ``[controller] type = "python"`` (README, "Python API").

- :mod:`auvsim.examples.pid`: decentralised PID (one loop per output), ``factory = "auvsim.examples.pid:make"``;
- :mod:`auvsim.examples.lqr`: LQR with integral action on a plant's linear model and the package's
  observer, ``factory = "auvsim.examples.lqr:make"``.
"""
