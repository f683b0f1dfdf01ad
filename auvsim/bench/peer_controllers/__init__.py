"""The peer controllers moved to :mod:`auvsim.autopilot.peers` (one autopilot package).

``auvsim.bench.peer_controllers`` and its modules ``discrete_mpc``, ``dompc`` and ``pycontrol`` stay importable:
each old module is the new module itself (the same object, so patching one patches the other).
"""

from auvsim.autopilot.peers import discrete_mpc, dompc, pycontrol

__all__ = ["discrete_mpc", "dompc", "pycontrol"]
