"""Moved to :mod:`auvsim.autopilot.peers.pycontrol`: this name is that module itself."""

import sys

from auvsim.autopilot.peers import pycontrol as _module

sys.modules[__name__] = _module
