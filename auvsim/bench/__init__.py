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
:mod:`.envs`        IMPC, PID and a random policy on the dm_control REMUS tasks (``bench envs``)
:mod:`.peers`       CMPC against discrete MPC, do-mpc and python-control (``bench peers``); the peer
                    controllers are in :mod:`.peer_controllers`
:mod:`.campaign`    serial against Dask campaign execution (``bench campaign``)
==================  =====================================================================================

Every module times through :mod:`.timing` (medians, a baseline of the same run) and prints through
:mod:`.table` (rich tables rendered to plain text).
"""
