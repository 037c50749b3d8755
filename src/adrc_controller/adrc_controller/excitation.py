"""Excitation for measuring the loop's frequency response: a periodic multisine or a
logarithmic chirp, added to the controller's output before the voltage limit, where a
drive's commissioning software injects its sweep (docs/graph.md).

Both are periodic with a period of ``N`` samples and are played from the episode's first
sample (sample index ``k`` of the episode, ``k mod N``), so that a recording holds whole
periods from a known start and the estimate (pso_tuner.frequency_response) can average
them. The multisine's lines lie on the period's DFT grid, log-spaced from
``excitation_low`` to ``excitation_high`` (each on a bin of its own), with Schroeder
phases for a low crest factor; the chirp sweeps the same band once per period. Either
is scaled so that its peak is ``excitation_amplitude`` (V).

Pure: no ROS; the settings are :data:`SPECS` (part of the controller's schema), the
design is :func:`design`, a frozen :class:`Excitation` with the period's samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from theodolite_common.schema import ParameterError, ParamSpec

# "none", not "off": YAML (ros2 param set, -p excitation:=...) reads off as false
KINDS = ("none", "multisine", "chirp")

SPECS = [
    ParamSpec(
        "excitation",
        "none",
        "excitation added to the output before the limit, for a frequency response "
        "measurement (theodolite-analyze measure): none, multisine or chirp; played from "
        "the episode's first sample",
        "",
        choices=KINDS,
    ),
    ParamSpec(
        "excitation_amplitude",
        0.1,
        "peak of the excitation (at most voltage_limit)",
        "V",
        lo=0.0,
        lo_open=True,
    ),
    ParamSpec("excitation_low", 2.0, "lowest excited frequency", "rad/s", lo=0.0, lo_open=True),
    ParamSpec(
        "excitation_high",
        200.0,
        "highest excited frequency (below the Nyquist frequency pi/sample_time)",
        "rad/s",
        lo=0.0,
        lo_open=True,
    ),
    ParamSpec(
        "excitation_lines",
        20,
        "multisine: number of log-spaced frequency lines",
        "",
        lo=1,
        hi=2000,
        integer=True,
    ),
    ParamSpec(
        "excitation_period",
        0.0,
        "period (multisine: at least the one its lowest line needs; chirp: the sweep's "
        "duration, 0 = 20 periods of the lowest frequency); 0 = the shortest",
        "s",
        lo=0.0,
        hi=3600.0,
    ),
]

MAX_PERIOD_SAMPLES = 10_000_000  # a period's table is held in memory: 80 MB at most


@dataclass(frozen=True)
class Excitation:
    """One period of the excitation: ``table[k mod N]`` is added at sample k."""

    kind: str
    table: np.ndarray  # V, N samples
    bins: np.ndarray  # DFT bins (of the period) that carry the excitation
    sample_time: float

    @property
    def period(self) -> int:
        return len(self.table)

    @property
    def frequencies(self) -> np.ndarray:
        """rad/s of the excited bins."""
        return 2 * math.pi * self.bins / (self.period * self.sample_time)

    def at(self, k: int) -> float:
        return float(self.table[k % len(self.table)])


def line_bins(low: float, high: float, lines: int, sample_time: float, period: float = 0.0):
    """(N, bins): the shortest period (at least ``period`` s) whose DFT grid holds
    ``lines`` distinct log-spaced bins from ``low`` to ``high`` rad/s."""
    ratio = high / low
    # the first bin is k_lo itself, so the second rounds onto it while k_lo (step - 1)
    # < 1/2 (step: the lines' ratio): the search starts there (counting up from 1 took
    # minutes for 2000 lines over 0.5 %) and ends where the period would be too long to
    # hold, or where none can (high / low beyond floats)
    k_max = MAX_PERIOD_SAMPLES * low * sample_time / (2 * math.pi)
    step = ratio ** (1.0 / (lines - 1)) if lines > 1 else math.inf
    k_lo = max(1, int(0.5 / (step - 1.0))) if step > 1.0 else 1
    if not (math.isfinite(ratio) and k_lo <= k_max):
        return MAX_PERIOD_SAMPLES + 1, np.array([0], dtype=np.int64)  # no period holds it
    while True:
        bins = np.unique(np.rint(np.geomspace(k_lo, k_lo * ratio, lines)).astype(np.int64))
        if len(bins) == lines or k_lo > k_max:
            break
        k_lo += 1
    n = max(round(2 * math.pi * k_lo / (low * sample_time)), round(period / sample_time))
    if n > round(2 * math.pi * k_lo / (low * sample_time)):
        # a longer period than the lines need: the same frequencies on its finer grid
        w0 = 2 * math.pi / (n * sample_time)
        bins = np.unique(np.rint(np.geomspace(low, high, lines) / w0).astype(np.int64))
    return n, bins


def _check(kind, amplitude, low, high, lines, period, sample_time, voltage_limit):
    if amplitude > voltage_limit:
        raise ParameterError(
            f"excitation_amplitude ({amplitude:g} V) is above voltage_limit ({voltage_limit:g} V)"
        )
    nyquist = math.pi / sample_time
    if not low < high < nyquist:
        raise ParameterError(
            f"the excitation band needs excitation_low < excitation_high < pi/sample_time: "
            f"{low:g}, {high:g}, {nyquist:.4g} rad/s"
        )
    if kind == "multisine":
        n, bins = line_bins(low, high, lines, sample_time, period)
        if n > MAX_PERIOD_SAMPLES or 2 * bins[-1] >= n:
            raise ParameterError(
                f"{lines} lines from {low:g} to {high:g} rad/s need a period of {n} samples "
                f"with bins up to {bins[-1]}: too long or above the Nyquist frequency"
            )
    elif (period or 40 * math.pi / low) / sample_time > MAX_PERIOD_SAMPLES:
        raise ParameterError("the chirp's period is too long (at most 1e7 samples)")


def check(cfg) -> None:
    """Refuse settings that give no excitation within the limit (ParameterError)."""
    if cfg.excitation == "none":
        return
    _check(
        cfg.excitation,
        cfg.excitation_amplitude,
        cfg.excitation_low,
        cfg.excitation_high,
        cfg.excitation_lines,
        cfg.excitation_period,
        cfg.sample_time,
        cfg.voltage_limit,
    )


def multisine(low, high, lines, amplitude, sample_time, period=0.0) -> Excitation:
    n, bins = line_bins(low, high, lines, sample_time, period)
    m = len(bins)
    phase = -math.pi * np.arange(m) * (np.arange(m) + 1) / m  # Schroeder
    spectrum = np.zeros(n // 2 + 1, dtype=complex)
    spectrum[bins] = np.exp(1j * phase)
    x = np.fft.irfft(spectrum, n)
    return Excitation("multisine", x * (amplitude / np.abs(x).max()), bins, sample_time)


def chirp(low, high, amplitude, sample_time, period=0.0) -> Excitation:
    """A logarithmic sweep from ``low`` to ``high`` rad/s over one period."""
    duration = period or 40 * math.pi / low
    n = round(duration / sample_time)
    t = np.arange(n) * sample_time
    rate = math.log(high / low) / duration
    x = amplitude * np.sin(low / rate * np.expm1(rate * t))
    w0 = 2 * math.pi / (n * sample_time)
    bins = np.arange(math.ceil(low / w0), math.floor(high / w0) + 1)
    return Excitation("chirp", x, bins, sample_time)


def design(cfg) -> Excitation | None:
    """The excitation of a controller configuration (None when off)."""
    if cfg.excitation == "none":
        return None
    if cfg.excitation == "multisine":
        return multisine(
            cfg.excitation_low,
            cfg.excitation_high,
            cfg.excitation_lines,
            cfg.excitation_amplitude,
            cfg.sample_time,
            cfg.excitation_period,
        )
    return chirp(
        cfg.excitation_low,
        cfg.excitation_high,
        cfg.excitation_amplitude,
        cfg.sample_time,
        cfg.excitation_period,
    )
