"""Moved to :mod:`auvsim.autopilot.peers.dompc`: this name is that module itself."""

import sys

from auvsim.autopilot.peers import dompc as _module

sys.modules[__name__] = _module
