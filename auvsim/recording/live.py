"""``auvsim run --view``: a run streamed to a local Rerun viewer sample by sample (see :mod:`auvsim.recording`)."""

from __future__ import annotations

import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from auvsim.recording.stream import Recorder, viewer_sink

__all__ = ["LiveView"]


class LiveView:
    """``auvsim run --view``: stream a run to a local Rerun viewer sample by sample, as it computes.

    The viewer is found or spawned by :func:`viewer_sink`; without one, :attr:`active` is False and
    :attr:`message` says why (the run then writes its recording file only). The live stream is for the
    viewer; the ``.rrd`` file of the run is written afterwards as without ``--view``. Pass it as the
    runner's ``on_sample`` hook: the runner calls :meth:`begin` with the channels, then it once a sample.

    Parameters
    ----------
    t_range : (float, float)
        The run's first and last sample times, s: the views open on the whole run.
    info : mapping, optional
        ``run/info`` text (description, parameters).
    flush_every : int
        Samples per batch sent to the viewer (10 at the default 0.1 s is one batch a simulated second).
    """

    def __init__(self, *, t_range: tuple[float, float], info: Mapping | None = None, flush_every: int = 10) -> None:
        sink, self.message = viewer_sink()
        self.active = sink is not None
        self._opts: dict[str, Any] = {"t_range": t_range, "info": info, "flush_every": flush_every}
        self._dir: str | None = None
        self._rec: Recorder | None = None

    def begin(self, names: Mapping, limits: Mapping | None, meta: Mapping | None) -> None:
        """Open the stream for these channels (``names``: outputs, inputs, states, model_states)."""
        import tempfile

        if not self.active or self._rec is not None:
            return
        self._dir = tempfile.mkdtemp(prefix="auvsim-view-")
        self._rec = Recorder(
            Path(self._dir) / "live.rrd", names=names, limits=limits, meta=meta, view=True, **self._opts
        )

    def __call__(self, k: int, sample: Mapping) -> None:
        """Send sample ``k`` (batched)."""
        if self._rec is None:
            return
        self._rec.log_sample(
            k,
            sample["t"],
            y=sample["y"],
            y_meas=sample.get("y_meas"),
            r=sample["r"],
            u=sample["u"],
            udot=sample["udot"],
            xhat=sample["xhat"],
            x=sample["x"],
            qp_iterations=sample["qp_iterations"],
            qp_time=sample["qp_time"],
            qp_active=sample["qp_active"],
            qp_solved=sample["qp_solved"],
        )

    def close(self) -> None:
        """Send what is buffered and drop the stream's scratch file."""
        if self._rec is not None:
            try:
                self._rec.close()
            finally:
                self._rec = None
                shutil.rmtree(self._dir or "", ignore_errors=True)
