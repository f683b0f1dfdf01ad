"""Rerun recordings of closed-loop runs (.rrd files; headless by default, no global state).

Every recording goes through its own :class:`rerun.RecordingStream` writing to a file
(``RecordingStream.save``, optionally also to a local viewer); nothing touches rerun's global
recording. Everything time-varying is sent in columns (``send_columns``) against two index
timelines: ``sim_time`` (simulated seconds, a duration timeline) and ``sample`` (the sample
index k). There is no ``log_time`` timeline.

Entity paths
------------
``<ch>`` is a channel named by its quantity (``"z [m]"`` -> ``z``, ``"screw speed"`` ->
``screw_speed``), ``<s>`` a plant state by name (``plant/x/theta``). A series is present when
the trajectory has it (limits only when set; ``observer`` only for controllers with an
observer; ``world`` only for the REMUS vehicle). Data are SI, as in the trajectory; an angle
channel (``[rad]``, ``[rad/s]``) also has a sibling ``…_deg`` in degrees (deg, deg/s) that the
views plot.

=================================  ======================================================
entity path                        content
=================================  ======================================================
``outputs/<ch>/y``, ``…/r``        output (the truth) and its set-point (Scalars, per sample)
``outputs/<ch>/y_meas``            what the controller saw of it: the sensor output (runs with ``[sensors]``)
``inputs/<ch>/u``, ``…/udot``      input and its rate u̇ (per second)
``observer/xhat/dxdt/<s>``         observer estimate of the model state's rate, ``dx/dt[s]``
``observer/xhat/y/<ch>``           observer estimate of the output, ``y[ch]``
``plant/x/<s>``                    plant state
``limits/<name>/<ch>``             a limit in force (``u_min u_max udot_min udot_max y_min
                                   y_max``): two rows, at the first and the last sample
``qp/iterations``, ``qp/solve_time_us``, ``qp/active``, ``qp/solved``: QP statistics
``run/info``                       scenario, description, parameters, stop reason, metrics
                                   (TextDocument, static, markdown)
``world``                          NED frame (x north, y east, z down) (ViewCoordinates)
``world/vehicle``                  REMUS pose: position, attitude (Transform3D)
``world/vehicle/hull``             hull, 1.33 m × 0.191 m (Ellipsoids3D, static)
``world/vehicle/rudder``           rudder turned by δr about body z (Transform3D + Boxes3D)
``world/vehicle/sternplane``       stern planes turned by δs about y (Transform3D + Boxes3D)
``world/trail``                    path travelled so far (LineStrips3D, ``send_columns``)
``world/setpoint/depth``           plate at the depth set-point (Boxes3D)
``world/setpoint/heading``         arrow along the heading set-point (Arrows3D)
``world/path/legs``, ``…/waypoints`` a guided run's legs and waypoints (LineStrips3D, Points3D, static)
``world/path/los_target``          the LOS look-ahead point per sample (Points3D)
``path/cross_track``               the cross-track error, m (Scalars)
=================================  ======================================================

Several runs in one recording (:func:`record_runs`; ``auvsim run A B``, ``auvsim sweep
--record``) put each run's tree under ``runs/<label>/`` (``runs/p_1_20/outputs/SME/y`` for ``p=1/20``); every
series is labelled ``"<label>: <channel>"`` and the views overlay the runs.

Before 0.4 of this layout channels and states were numbered (``outputs/0/y``,
``plant/x/3``, ``observer/xhat/12``) and limits were a constant row per sample; the top-level
structure is unchanged.

The default blueprint shows the whole run on every time-series view (a visible time range and
an x axis from the first to the last sample, linked across plots): outputs with set-points and
output limits, inputs with amplitude limits, input rates with rate limits (one view per
channel), QP statistics (only when a QP was solved), the plant states grouped by unit
(positions, angles, linear and angular velocities; for REMUS x, y are in the 3D view instead),
the observer estimate grouped the same way, a text view of ``run/info`` and, for REMUS, an
overview of ``world`` and a chase view tracking the vehicle.

A run that stops early: the runner raises :class:`~auvsim.errors.SimulationError` carrying
everything computed; :func:`record_partial` writes it. Loops of your own can stream samples
with :class:`Recorder` (``with Recorder(path, names=...) as rec: rec.log_sample(k, t, ...)``),
which leaves a readable file of what was logged even when the loop raises.

Files are written atomically: rerun writes to a hidden temporary file next to the
``.rrd`` (``.<name>.tmp-<pid>-<random>``), which replaces the ``.rrd`` once it is complete
(:mod:`auvsim.outputs`). A process killed meanwhile leaves the previous file, never a
truncated one; :func:`record_trajectory` is all or nothing.

The package: :mod:`~auvsim.recording.layout` (entity paths), :mod:`~auvsim.recording.blueprint` (the default
views), :mod:`~auvsim.recording.writer` (one run's entities), :mod:`~auvsim.recording.stream` (:class:`Recorder`,
the viewer sink and the ``record_*`` front doors) and :mod:`~auvsim.recording.live` (:class:`LiveView`); every
public name is importable from here. The output-path checks are :mod:`auvsim.outputs`'
(``check_writable`` = :func:`auvsim.outputs.check_output`, ``check_writable_dir`` =
:func:`auvsim.outputs.check_output_dir`); the viewer's port is :data:`auvsim.recording.stream.VIEWER_PORT`.
"""

from __future__ import annotations

from auvsim.outputs import check_output as check_writable
from auvsim.outputs import check_output_dir as check_writable_dir
from auvsim.recording.layout import APPLICATION_ID, LIMIT_NAMES, TIMELINE, entity_paths, is_remus
from auvsim.recording.live import LiveView
from auvsim.recording.stream import VIEWER_PORT as VIEWER_PORT  # read it; set it in auvsim.recording.stream
from auvsim.recording.stream import (
    Recorder,
    record_partial,
    record_runs,
    record_trajectory,
    viewer_sink,
)
from auvsim.recording.stream import _with_stop as _with_stop

__all__ = [
    "APPLICATION_ID",
    "LIMIT_NAMES",
    "TIMELINE",
    "LiveView",
    "Recorder",
    "check_writable",
    "check_writable_dir",
    "entity_paths",
    "is_remus",
    "record_partial",
    "record_runs",
    "record_trajectory",
    "viewer_sink",
]
