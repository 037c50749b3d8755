"""What every optimiser run is given and what it returns, apart from any optimiser.

:class:`OptimizerSettings` holds the box, the budget (``iterations`` generations of
``particles`` candidates), the seed, the method and the objective's screening and
pruning switches; the PSO coefficients among them are the paper's (model.md
"Tuning"). :class:`OptimizerResult` is what :func:`optimizers.minimize` returns for
every method. ``PSOSettings`` and ``PSOResult`` are the names these had when PSO was
the only optimiser; they stay as aliases, and a scenario's ``[pso]`` table (also
readable as ``[tuning]``) is an :class:`OptimizerSettings`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

#: The methods the package ships (optimizers.METHODS runs them). A benchmark may add
#: its own with optimizers.register, which extends this list.
METHOD_NAMES: list[str] = ["portfolio", "pso", "de"]


def check_method(method: str) -> str:
    """``method`` if it is known, else ValueError naming the choices."""
    if method not in METHOD_NAMES:
        raise ValueError(f"unknown optimizer method {method!r}; choose one of {METHOD_NAMES}")
    return method


@dataclass(frozen=True)
class OptimizerSettings:
    """An optimiser run's settings; the budget and PSO coefficients are the paper's
    (model.md "Tuning"), the method the portfolio (``method = "pso"``: the paper's)."""

    iterations: int = 250  # G: generations of the budget
    particles: int = 30  # m: candidates per generation
    inertia: float = 0.6  # omega (PSO)
    c1: float = 1.5  # pull towards the particle's own best (PSO)
    c2: float = 1.5  # pull towards the swarm's best (PSO)
    parameters: tuple[str, ...] = ("beta1", "beta2", "beta3")  # D = 3, the ESO gains
    lower: tuple[float, ...] = (1.0, 1.0, 1.0)
    upper: tuple[float, ...] = (200.0, 5000.0, 20000.0)
    velocity_fraction: float = 0.2  # |v_d| <= this share of (upper_d - lower_d) (PSO)
    seed: int = 0
    screen: bool = True  # skip linear-ESO candidates that fail Routh-Hurwitz
    # also skip nonlinear-ESO candidates that fail the small-signal test (model.md only
    # counts them): the observer test as a constraint, not a warning
    observer_constraint: bool = False
    # stop an episode once it is sure to score worse than the reference the method
    # compares it with (exact: the run is unchanged); its score is then reported as inf
    prune: bool = True
    # the optimiser optimizers.minimize runs on the iterations x particles budget:
    # "portfolio" (DE restarts and a polish, which finds narrow good regions), "pso"
    # (the paper's, for its reproduction) or "de"; see optimizers.METHODS
    method: str = "portfolio"
    # minimum loop margins a candidate must keep on the plant's linear part (0: none),
    # with margin_delay samples of computation delay (pso_tuner.analysis): a candidate
    # short of them is screened out like an unstable observer. NLSEF law only
    min_gain_margin_db: float = 0.0
    min_phase_margin_deg: float = 0.0
    margin_delay: int = 1

    def __post_init__(self):
        object.__setattr__(self, "parameters", tuple(self.parameters))
        object.__setattr__(self, "lower", tuple(float(x) for x in self.lower))
        object.__setattr__(self, "upper", tuple(float(x) for x in self.upper))
        d = len(self.parameters)
        if d == 0 or len(self.lower) != d or len(self.upper) != d:
            raise ValueError("parameters, lower and upper need the same, non-zero length")
        if not all(lo < hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise ValueError(f"every lower bound must be below its upper bound: {self}")
        if self.iterations < 1 or self.particles < 1:
            raise ValueError("iterations and particles must be >= 1")
        if not 0 < self.velocity_fraction <= 1:
            raise ValueError("velocity_fraction must be in (0, 1]")
        check_method(self.method)
        self.margins  # noqa: B018 (checks the margin settings now)

    @property
    def margins(self):
        """The :class:`analysis.MarginRequirement` of these settings."""
        # imported here: analysis loads python-control, which only margins need
        from .analysis import MarginRequirement

        return MarginRequirement(
            self.min_gain_margin_db, self.min_phase_margin_deg, self.margin_delay
        )

    @property
    def dimensions(self) -> int:
        return len(self.parameters)

    @property
    def budget(self) -> int:
        """Fitness evaluations the run may start: iterations x particles."""
        return self.iterations * self.particles

    def replace(self, **changes) -> OptimizerSettings:
        return dataclasses.replace(self, **changes)


PSOSettings = OptimizerSettings


@dataclass
class OptimizerResult:
    """Outcome of an optimiser run.

    ``history[g]`` is the best fitness after generation ``g`` (the paper's Fig. 9);
    ``fitness[g]`` and ``positions[g]`` every candidate's score and place in it. With
    :class:`objective.EpisodeFitness`, inf marks a candidate screened out or an episode
    stopped early because it was sure to score worse than its reference.
    """

    best: np.ndarray
    best_fitness: float
    history: np.ndarray
    fitness: np.ndarray
    positions: np.ndarray
    settings: OptimizerSettings
    wall_time: float = 0.0
    info: dict = field(default_factory=dict)

    def best_values(self) -> dict[str, float]:
        return dict(zip(self.settings.parameters, self.best.tolist(), strict=True))


PSOResult = OptimizerResult
