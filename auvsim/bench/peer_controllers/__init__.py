"""The peers CMPC is benchmarked against in ``auvsim bench peers``, one controller per module.

:mod:`.discrete_mpc`
    :class:`~.discrete_mpc.DiscreteMPC`: a conventional discrete-time MPC (condensed DAQP or sparse OSQP).
:mod:`.dompc`
    :class:`~.dompc.DoMPCController`: do-mpc (CasADi + IPOPT).
:mod:`.pycontrol`
    :class:`~.pycontrol.PythonControlMPC`: python-control's ``create_mpc_iosystem``.

Each follows the ``reset(y0, u0)`` / ``step(meas, r) -> Move`` controller protocol and uses CMPC's observer.
"""
