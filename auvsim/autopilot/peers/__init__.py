"""The peer MPCs of the REMUS and thesis plants that CMPC is benchmarked against (``auvsim bench peers``), one per
module.

:mod:`.discrete_mpc`
    :class:`~.discrete_mpc.DiscreteMPC`: a conventional discrete-time MPC (condensed DAQP or sparse OSQP).
:mod:`.dompc`
    :class:`~.dompc.DoMPCController`: do-mpc (CasADi + IPOPT).
:mod:`.pycontrol`
    :class:`~.pycontrol.PythonControlMPC`: python-control's ``create_mpc_iosystem``.

Each follows the ``reset(y0, u0)`` / ``step(meas, r) -> Move`` controller protocol and uses CMPC's observer.
"""
