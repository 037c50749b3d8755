"""Reference profiles an episode can run on the controller's own clock."""

import math

import numpy as np

#: The identification experiment (pso_tuner.identify says what each part shows):
#: (kind, value, duration s); a hold's value is its level in deg (None: stay), a ramp's
#: its rate in deg/s from the level reached.
IDENTIFICATION = (
    ("hold", 0.0, 0.5),
    ("hold", 0.5, 1.5),
    ("hold", -0.5, 1.5),
    ("hold", 2.0, 2.0),
    ("hold", -2.0, 2.0),
    ("hold", -1.0, 1.0),
    ("ramp", 0.2, 10.0),
    ("ramp", -0.5, 4.0),
    ("ramp", 5.0, 4.0),
    ("hold", None, 1.0),
    ("ramp", -5.0, 4.0),
    ("hold", None, 1.0),
)


def reference_at(mode: str, t: float, target: float, rate: float, start: float = 0.0) -> float:
    """Reference (rad) at time ``t`` (s) since the episode began, from ``start`` (rad).

    ``step``: the target from t = 0 on. ``ramp``: from ``start`` towards the target at
    ``rate`` rad/s, then held. (``identify`` is sample-indexed: :func:`identification_profile`.)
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


def identification_profile(sample_time: float = 0.001, scale: float = 1.0) -> np.ndarray:
    """The identification experiment as a reference (rad per sample, from 0), its
    durations ``scale`` times those of :data:`IDENTIFICATION`.

    Segments (degrees, seconds): rest; steps of +-0.5 and +-2 deg; slow ramps through
    zero at 0.2 and 0.5 deg/s; a 5 deg/s constant-speed run over 20 deg and back.
    Sample k of an episode is element k; past the end the last value holds.
    """
    if not (sample_time > 0 and scale > 0):
        raise ValueError("sample_time and scale must be > 0")
    out: list[np.ndarray] = []
    level = 0.0
    for kind, value, duration in IDENTIFICATION:
        n = max(1, int(round(duration * scale / sample_time)))
        if kind == "hold":
            level = level if value is None else value
            out.append(np.full(n, level))
        else:
            seg = level + value * sample_time * np.arange(1, n + 1)
            level = float(seg[-1])
            out.append(seg)
    return np.concatenate(out) * (math.pi / 180.0)
