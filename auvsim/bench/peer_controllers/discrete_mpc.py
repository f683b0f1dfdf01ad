"""Moved to :mod:`auvsim.autopilot.peers.discrete_mpc`: this name is that module itself."""

import sys

from auvsim.autopilot.peers import discrete_mpc as _module

sys.modules[__name__] = _module
