"""Reference profiles an episode can run on the controller's own clock."""

import math


def reference_at(mode: str, t: float, target: float, rate: float, start: float = 0.0) -> float:
    """Reference (rad) at time ``t`` (s) since the episode began, from ``start`` (rad).

    ``step``: the target from t = 0 on. ``ramp``: from ``start`` towards the target at
    ``rate`` rad/s, then held.
    """
    if mode == "step":
        return target
    if mode == "ramp":
        if rate <= 0:
            raise ValueError("a ramp needs rate > 0")
        span = target - start
        travelled = rate * max(t, 0.0)
        if travelled >= abs(span):
            return target
        return start + math.copysign(travelled, span)
    raise ValueError(f"no profile for reference mode {mode!r}")
