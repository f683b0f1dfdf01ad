"""Every benchmark of ``auvsim bench``, one module each.

==================  =====================================================================================
module              what it measures
==================  =====================================================================================
:mod:`.design`      the exact (Gramian) Laguerre design against the Riemann sum (``bench design``)
:mod:`.loop`        µs per closed-loop step: extruder, IMPC, bare vehicle, NMPC and the REMUS loop
                    (``bench loop``)
:mod:`.impc`        IMPC against CMPC controller time on the tanks (rows of ``bench loop``)
:mod:`.nmpc`        µs per step of the chapter 5 NMPC variants (rows of ``bench loop``)
:mod:`.qp`          the §3.6 QP-method comparison and per-QP statistics (``bench qp``)
:mod:`.envs`        the autopilots (MPC, NMPC, PID, IMPC) and a random policy on the dm_control REMUS
                    tasks (``bench envs``)
:mod:`.envelope`    what the pitch envelope |θ| ≤ 30° is worth on the depth tasks (``bench envelope``)
:mod:`.peers`       CMPC against discrete MPC, do-mpc and python-control (``bench peers``)
==================  =====================================================================================

``bench campaign`` (serial against Dask campaign execution) lives with what it measures, in
:mod:`auvsim.campaign.benchmark`: the campaign layer sits beside the benchmarks, not below them.

The benches only measure: every controller they run is an autopilot of :mod:`auvsim.autopilot` (the PID, MPC,
IMPC and NMPC agents, the peer MPCs), built there. The old homes of those controllers (``bench.envs``'s agent
classes and tunings, ``bench.nmpc_agent``, ``bench.peer_controllers``, ``bench.vector_env.BatchPIDAgent``,
``bench.envelope.PitchProfileAgent``) re-export them.

Every module times through :mod:`auvsim.timing` (medians, a baseline of the same run) and prints through
:mod:`.table` (rich tables rendered to plain text).
"""
