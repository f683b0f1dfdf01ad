"""A plant's declared input saturation (``input_range``) as two arrays: part of the plant protocol.

A plant may declare ``input_range``, a (lo, hi) pair per input (None or ±inf where unbounded): it saturates what
it is sent there itself. The runners record the clip (:mod:`auvsim.runner`) and the batched linear plant stacks
it (:class:`auvsim.batch.linear.BatchLinearPlant`); both read it through :func:`input_bounds`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from auvsim.errors import AuvsimError

__all__ = ["input_bounds"]


def input_bounds(plant: Any, r_dim: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The plant's ``input_range`` as (lo, hi).

    Parameters
    ----------
    plant : Plant
        Anything; its ``input_range`` attribute (absent or None: unbounded) is read.
    r_dim : int
        The number of inputs r.

    Returns
    -------
    tuple of ndarray, shape (r,) each, or None
        (lo, hi) in the inputs' units, ±inf where unbounded; None without an ``input_range`` or where every
        bound is infinite.

    Raises
    ------
    AuvsimError
        ``input_range`` has other than r entries.
    """
    rng = getattr(plant, "input_range", None)
    if rng is None:
        return None
    pairs = list(rng)
    if len(pairs) != r_dim:
        raise AuvsimError(f"{getattr(plant, 'name', 'plant')}.input_range has {len(pairs)} entries for {r_dim} inputs")
    lo, hi = np.full(r_dim, -np.inf), np.full(r_dim, np.inf)
    for i, pair in enumerate(pairs):
        if pair is None:
            continue
        a, b = pair
        lo[i] = -np.inf if a is None else float(a)
        hi[i] = np.inf if b is None else float(b)
    if np.all(np.isinf(lo)) and np.all(np.isinf(hi)):
        return None
    return lo, hi
