"""Tracking differentiator (paper eq. 8): a time-optimal, bounded-acceleration
profile v1 of the command v, with its velocity v2 and acceleration fh.

The block is its JIT-compiled sample, :func:`td_update`; its settings (``r``, ``h0``,
``sample_time``) are :class:`~adrc_controller.config.ControllerConfig` fields, checked
there, and :func:`~adrc_controller.controller.controller_step` runs it.
"""

from __future__ import annotations

from numba import njit

from .fhan import fhan


@njit(cache=True)
def td_update(v1, v2, v, r, h0, h):
    """One TD sample: returns (v1, v2, fh) with fh = fhan(v1 - v, v2, r, h0)."""
    fh = fhan(v1 - v, v2, r, h0)
    return v1 + h * v2, v2 + h * fh, fh
