"""The tuning objective: the ITAE of simulated episodes for a batch of gain vectors.

:class:`EpisodeFitness` scores controller gain vectors (m x D positions -> m scores)
by the ITAE of one simulated episode each (the batch simulator's fast path), with the
observer-stability screening model.md asks for: a linear ESO that fails Routh-Hurwitz
(``b1 b2 > b3``) scores worst without an episode; for the nonlinear ESO the
small-signal test only counts and warns (or, as a constraint, screens). An optional
bound per candidate lets an episode stop once it is sure to score above it (pruning);
any optimiser of :mod:`optimizers` runs on it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from adrc_controller.config import (
    G_B1,
    G_B2,
    G_B3,
    G_DELTA,
    G_LINEAR,
    GAIN_FIELDS,
    ControllerConfig,
)
from adrc_controller.eso import hurwitz_stable

from . import sim

#: Settings that enter the kernel's gain row unchanged: a particle dimension writes
#: them straight into it.
DIRECT_GAINS = ("beta1", "beta2", "beta3", "kp", "kd", "r", "b0",
                "ntsm_beta", "ntsm_k", "ntsm_lg", "ntsm_eta")  # fmt: skip
#: Index in the gain row of each of DIRECT_GAINS.
GAIN_INDEX = {name: GAIN_FIELDS.index(name) for name in DIRECT_GAINS}


def eso_gains_of(row: np.ndarray) -> tuple[float, float, float]:
    return float(row[G_B1]), float(row[G_B2]), float(row[G_B3])


def observer_check(row: np.ndarray) -> tuple[bool, bool]:
    """(is the ESO linear, does it pass Routh-Hurwitz) for one gain row.

    Nonlinear ESOs are tested on fal's small-signal gains (model.md "Tuning").
    """
    linear = row[G_LINEAR] != 0.0
    kind = "linear" if linear else "nonlinear"
    return linear, hurwitz_stable(eso_gains_of(row), float(row[G_DELTA]), kind)


class EpisodeFitness:
    """ITAE of one simulated episode per particle, for an optimiser over controller gains.

    ``batch`` (from :func:`sim.make_batch`) is the episode every particle runs; its
    gain rows are the base the particle's dimensions ``parameters`` overwrite. Counts
    episodes simulated, candidates screened out (linear ESO, Routh-Hurwitz fails)
    and nonlinear-ESO candidates that fail the small-signal test (only counted).
    """

    def __init__(
        self,
        batch: sim.Batch,
        parameters: Sequence[str],
        base: ControllerConfig,
        screen: bool = True,
        margins=None,
        observer_constraint: bool = False,
    ):
        self.batch = batch
        self.parameters = tuple(parameters)
        self.base = base
        self.screen = screen
        self.observer_constraint = observer_constraint
        # (plant, analysis.MarginRequirement): candidates short of the margins on that
        # plant's linear part are screened out
        self.margins = margins if margins is not None and margins[1].active else None
        if self.margins is not None:
            self._check_margins_apply()
        self.margin_screened = 0
        self.base_gains = base.gains()
        self.simulated = 0
        self.screened = 0
        self.small_signal_unstable = 0
        self.samples = 0  # closed-loop samples simulated (fewer than episodes x length
        # when pruning stops episodes early)
        self.pruned = 0  # episodes stopped early

    def gain_rows(self, pos: np.ndarray) -> np.ndarray:
        """One kernel gain row per particle position (m x D)."""
        G = np.tile(self.base_gains, (pos.shape[0], 1))
        direct = all(p in GAIN_INDEX for p in self.parameters)
        for i, row in enumerate(pos):
            if direct:  # the fast way: write the gains into the row
                for name, value in zip(self.parameters, row, strict=True):
                    G[i, GAIN_INDEX[name]] = value
            else:  # derived gains (omega_o, omega_c, ...): let the config compute them
                values = dict(zip(self.parameters, row.tolist(), strict=True))
                G[i] = self.base.replace(**values).gains()
        return G

    def _check_margins_apply(self):
        from .analysis import linear_gains

        linear_gains(self.base)  # NotLinearisable (a ValueError) for NTSM: say so now
        try:
            self.base.replace(**dict.fromkeys(self.parameters, 1.0))
        except (TypeError, ValueError) as err:
            raise ValueError(
                f"margins need tuned parameters that are controller settings: {err}"
            ) from None

    def screen_margins(self, pos: np.ndarray, active: np.ndarray) -> None:
        """Clear ``active`` for the candidates short of the required margins."""
        if self.margins is None:
            return
        plant, need = self.margins
        for i in np.flatnonzero(active):
            cfg = self.base.replace(**dict(zip(self.parameters, pos[i].tolist(), strict=True)))
            if not need.met(plant, cfg):
                active[i] = False
                self.margin_screened += 1

    def __call__(self, pos: np.ndarray, bound: np.ndarray | None = None) -> np.ndarray:
        if pos.shape[0] != self.batch.n:  # the kernel would read past the batch's rows
            raise ValueError(f"{pos.shape[0]} positions for a batch of {self.batch.n}")
        G = self.gain_rows(pos)
        active = np.ones(G.shape[0], dtype=np.bool_)
        for i in range(G.shape[0]):
            linear, stable = observer_check(G[i])
            if linear and not stable and self.screen:
                active[i] = False
            elif not linear and not stable:
                self.small_signal_unstable += 1
                active[i] = not self.observer_constraint
        self.screen_margins(pos, active)
        self.screened += int(np.sum(~active))
        self.simulated += int(np.sum(active))
        self.batch.G = np.ascontiguousarray(G)
        W, used = sim.run_itae(self.batch, active, bound, return_used=True)
        self.samples += int(np.sum(used))
        # a stopped episode's partial sum is only a lower bound: report it as inf (worse
        # than that particle's best) so no one mistakes it for a score
        stopped = active & (used < self.batch.n_samples)
        self.pruned += int(np.sum(stopped))
        W[stopped] = math.inf
        return W


def best_of(fit, result, base, parameters):
    """The optimum's gain row; whether its ESO is linear and passes the observer test;
    its ControllerConfig, None where tuned beta1..3 meet a linear ESO (which takes its
    gains from omega_o, so they have no config form)."""
    best_row = fit.gain_rows(result.best[None, :])[0]
    linear, stable = observer_check(best_row)
    betas_on_linear = linear and any(p.startswith("beta") for p in parameters)
    config = None if betas_on_linear else base.replace(**result.best_values())
    return best_row, linear, stable, config
