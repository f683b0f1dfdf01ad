"""The shooting NMPC agent moved to :mod:`auvsim.autopilot.nmpc` (one autopilot package); re-exported here."""

from auvsim.autopilot.nmpc import NMPC_TUNING, PATH_LOOKAHEAD, NMPCAgent

__all__ = ["NMPC_TUNING", "PATH_LOOKAHEAD", "NMPCAgent"]
