"""The paper's claims as a table, one row each, and how a row is judged.

A row names what is measured (:class:`M`), the paper's value, the tolerance and the
kind of comparison; :func:`judge` turns a row and its measurement (one value or list
per friction model) into a verdict. The texts of a row are templates: ``{paper}``,
``{first}`` and ``{last}`` come from the row's own value, every other field from the
measurement (``sweep_evidence``, ``s4_evidence``), so no number in them is typed twice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from theodolite_common.metrics import BAND

from .study import CLOSE, DEG, FRICTIONS, PAPER_GAINS, PAPER_TABLE2

#: Verdicts from best to worst; a row's ``ceiling`` caps it.
RANKS = ("reproduced", "reproduced with", "partly", "not reproduced")
KINDS = ("≈", "falls", "rises", "≈ each", "above", "≈ and below", "never", "holds", "under")


@dataclass(frozen=True)
class M:
    """What is measured: a metric of the picked candidates in paper units, no limit
    (S1-S3) or ±9 V (S4), or a measurement of its own (``sweep_evidence.SPECIAL``,
    ``s4_evidence.SPECIAL``). ``pick``: an index, a slice, or S4 candidate keys;
    ``show``: S4 candidates listed beside the measured ones."""

    metric: str
    pick: object = None
    scale: float = 1.0
    show: tuple = ()


@dataclass(frozen=True)
class Row:
    id: str
    claim: str
    measure: M
    paper: float | tuple | None  # None: qualitative
    unit: str
    kind: str
    tol: float = CLOSE  # relative for the ≈ kinds, a bound for "under"
    partial_tol: float | None = None  # "≈": the looser distance that still counts partly
    ceiling: str = ""  # the best verdict the claim can get (the paper leaves out the test)
    qualitative: str = ""  # the paper column where ``paper`` is None
    cause: str = ""

    @property
    def scenario(self) -> str:
        return self.id.split("-")[0]


@dataclass
class Claim:
    id: str
    scenario: str
    text: str
    paper: str
    ours: str
    test: str
    verdict: str
    cause: str = ""
    values: dict = field(default_factory=dict)  # friction -> what was compared


def close(ours: float, paper: float, tol: float = CLOSE) -> bool:
    """``ours`` within ``tol`` (relative) of ``paper``; never for NaN or inf."""
    return math.isfinite(ours) and abs(ours - paper) <= tol * abs(paper)


def as_inf(x: float) -> float:
    """NaN convergence time (never converged) ranks as infinitely slow."""
    return math.inf if math.isnan(x) else x


def trend(values, decreasing: bool = True) -> str:
    """'monotone' if every step goes the claimed way (ties allowed), 'overall' if only
    the ends do, else 'no'."""
    v = [as_inf(x) for x in values]
    sign = -1.0 if decreasing else 1.0
    steps = [
        sign * (b - a) >= 0 or (math.isinf(a) and a == b) for a, b in zip(v, v[1:], strict=False)
    ]
    ends = sign * (v[-1] - v[0]) > 0 if not (math.isinf(v[0]) and math.isinf(v[-1])) else False
    if all(steps) and ends:
        return "monotone"
    return "overall" if ends else "no"


def verdict(full: dict, partial: dict | None = None) -> str:
    """From per-friction outcomes: reproduced (both), with one friction model only,
    partly (a trend or the order of magnitude), or not reproduced."""
    ok = [f for f in FRICTIONS if full.get(f)]
    if len(ok) == len(FRICTIONS):
        return "reproduced"
    if ok:
        return f"reproduced with {ok[0]} friction only"
    if partial and any(partial.get(f) for f in FRICTIONS):
        return "partly"
    return "not reproduced"


def passes(row: Row, v) -> tuple[bool, bool]:
    """(full, partial) for one friction model's measurement ``v``."""
    kind, _, direction = row.kind.partition(", ")
    if kind == "≈":
        loose = row.partial_tol is not None and close(v, row.paper, row.partial_tol)
        return close(v, row.paper, row.tol), loose
    if kind in ("falls", "rises"):
        t = trend(v, decreasing=kind == "falls")
        return t == "monotone", t == "overall"
    if kind == "≈ each":
        each = all(close(a, b, row.tol) for a, b in zip(v, row.paper, strict=True))
        if not direction:
            return each, False
        t = trend(v, decreasing=direction == "falls")
        return each and t == "monotone", t != "no"
    if kind == "above":
        return v[0] > v[1], False
    if kind == "≈ and below":
        return close(v[0], row.paper[0], row.tol) and v[0] < v[1], v[0] < v[1]
    if kind == "never":
        return all(math.isnan(x) for x in v), any(math.isnan(x) for x in v)
    if kind == "holds":
        return all(v), any(v)
    if kind == "under":
        return v < row.tol, False
    raise ValueError(f"{row.id}: unknown comparison kind {row.kind!r}")


def judge(row: Row, values: dict) -> str:
    """The verdict of ``row`` on its measurement, friction model -> value."""
    outcomes = {f: passes(row, v) for f, v in values.items()}
    out = verdict({f: o[0] for f, o in outcomes.items()}, {f: o[1] for f, o in outcomes.items()})
    if row.ceiling and rank(out) < rank(row.ceiling):
        out = row.ceiling
    if row.kind == "holds" and out == "not reproduced":
        n = len(next(iter(values.values())))
        out += f": {'both' if n == 2 else 'every'} test{'s' if n > 1 else ''} fail"
    return out


def rank(v: str) -> int:
    return next(i for i, r in enumerate(RANKS) if v.startswith(r) and (i or v == r))


def test_text(row: Row, names: tuple = ()) -> str:
    """How the row is judged, in words, for the table."""
    kind, _, direction = row.kind.partition(", ")
    within = f"within {row.tol:.0%}"
    if kind == "≈":
        loose = f"; partly: at most {1 + row.partial_tol:g}× the paper's" if row.partial_tol else ""
        return within + loose
    if kind in ("falls", "rises"):
        return f"{kind} at every step; partly: first to last"
    if kind == "≈ each":
        if not direction:
            return f"each {within}"
        return f"each {within} and {direction} at every step; partly: {direction} overall"
    if kind == "above":
        return f"{names[0]} > {names[1]}"
    if kind == "≈ and below":
        return f"{names[0]} {within} and < {names[1]}; partly: < {names[1]}"
    if kind == "never":
        return "none converges; partly: some"
    if kind == "holds":
        return "every test passes"
    cap = f"; at most {row.ceiling}" if row.ceiling else ""
    return f"< {row.tol:.0%} of the step{cap}"


def paper_text(row: Row) -> str:
    """The paper column: the row's value with its unit, or its qualitative note."""
    if row.paper is None:
        return row.qualitative
    sep = "" if row.unit in ("°", "") else " "
    if row.kind == "≈ each" and row.scenario == "S4":
        return "(" + ", ".join(f"{x:.10g}" for x in row.paper) + ")"
    if isinstance(row.paper, tuple) and row.kind == "≈ and below":
        return " vs ".join(f"{x:g}{sep}{row.unit}" for x in row.paper)
    if isinstance(row.paper, tuple):
        return ", ".join(f"{x:g}" for x in row.paper) + f"{sep}{row.unit}"
    return f"{row.paper:g}{sep}{row.unit}"


def row_fields(row: Row) -> dict:
    """The template fields a row gives itself."""
    if row.paper is None:
        return {}
    values = row.paper if isinstance(row.paper, tuple) else (row.paper,)
    return {
        "paper": paper_text(row),
        "first": f"{values[0]:g}",
        "last": f"{values[-1]:g}",
    }


_TABLE2 = list(zip(*PAPER_TABLE2.values(), strict=True))


@dataclass
class Study:
    """Everything the claims are judged on."""

    sweeps: dict  # name -> (units, friction, limit) -> SweepRun
    s4: dict  # (units, friction) -> S4Run
    noise_free: dict = field(default_factory=dict)  # S1 chatter without encoder noise


@dataclass
class Measured:
    values: dict  # friction -> what the row's comparison takes
    ours: str  # the table's "ours" column
    fields: dict  # template fields for the row's texts
    names: tuple = ()  # what the compared values are, for the test column


def evaluate(row: Row, measured: Measured) -> Claim:
    """A row and its measurement as a claim of the report, texts filled in."""
    fields = {**measured.fields, **row_fields(row)}
    return Claim(
        id=row.id,
        scenario=row.scenario,
        text=row.claim.format(**fields),
        paper=row.qualitative.format(**fields) if row.paper is None else paper_text(row),
        ours=measured.ours,
        test=test_text(row, measured.names),
        verdict=judge(row, measured.values),
        cause=row.cause.format(**fields),
        values=measured.values,
    )


_S1_1 = (
    "After the ramp every loop ends in stick-slip hunting: the shaft sticks, the ESO's z3 "
    "integrates the error into a voltage ramp until breakaway, and the axis slips to the "
    "other side. The hunting amplitude (steady error {steady}) decides 'convergence' "
    "against the {band} band: {outside} hunts outside it, {first_label} ramps so slowly "
    "that it has not slipped again by {duration}."
)
_S1_2 = (
    "Our {label} loop follows the {rate} ramp inside the {band_pct} band ({band}) from "
    "{conv} on and then hunts with a mean error of {steady}. The paper's {paper} implies "
    "a slow final creep that neither friction model produces; its plant evidently "
    "responded more slowly (see S2-3, S3-1)."
)
_S1_3 = (
    "See S1-1: {outside} hunts outside the band; {inside} overshoots the end of the ramp "
    "by {inside_over} and sticks there, inside the band, while its slow observer ramps the "
    "voltage towards the next slip (past {duration})."
)
_S2_5 = (
    "Not identified. Our {label} loop (kp = {kp}, kd = {kd}) creeps to the target and "
    "friction brakes it {over} past; a {paper} overshoot needs a plant that coasts much "
    "further, i.e. less effective friction than Table 1's fc = {fc} N·m."
)
_S2_6 = (
    "Undulation: total variation of ω beyond one rise and stop. It peaks at {peaks} (most "
    "hunting slips) and is smallest at {lows}. With slide friction the velocity chatters "
    "about zero at rest (sgn(0) = 0, no stick test), which adds to every loop's figure."
)
_S3_1 = (
    "{match} match{match_s}. Our shaft follows the TD's peak velocity √(A·r) (A = {step}) "
    "within {ours_td} %; the paper's stays {paper_below} % below it ({labels}): its plant "
    "lagged its profile."
)
_S3_3 = (
    "With model.md's definition (max |yr − y|) a step's error is the step itself, {step} "
    "for every r. The paper's numbers fit no error we can form: against the TD profile v1 "
    "ours are {ratio}× smaller and {grow} with r. Definition unknown."
)
_S4_2 = (
    "A different model has a different optimum (our plant responds faster, S2–S3). Over "
    "the {pso_duration} tuning episode ours score {scores}. ITAE is dominated by the "
    "TD-limited rise ({rise} for {step} at r = {r}), so its optimum is flat{bound}"
)
_S4_3 = (
    "Routh-Hurwitz needs β1β2 > β3. fal's gain falls for larger errors, so the observer "
    "does not diverge but leaves a limit cycle: over {long} the paper's gains end at a mean "
    "|yr − θ| of {level} in the last window, and are within 10 % of it from the window "
    "starting at {reached} on (long-episode table)."
)
_S4_9 = (
    "The NTSM law feeds the TD's acceleration fh forward and breaks the shaft loose at "
    "once; the NLSEF waits for the error to build the {breakaway} breakaway voltage "
    "(fs·Ra/kT), so the conventional response starts (moves {started} of the step) "
    "{delay} later and then rises faster."
)

# fmt: off
#: The paper's claims, one row each; texts are templates (see the module docstring).
CLAIMS = (
    Row("S1-1", "larger ω0 converges faster", M("convergence_time"), None, "s", "falls",
        qualitative="qualitative; of {labels} only {last_label} converges", cause=_S1_1),
    Row("S1-2", "{label} converges in ≈ {paper}", M("convergence_time", -1), 28.0, "s", "≈",
        cause=_S1_2),
    Row("S1-3", "{labels} do not converge (in the {duration} shown)",
        M("convergence_time", slice(0, 2)), None, "s", "never",
        qualitative="neither converges", cause=_S1_3),
    Row("S1-4", "larger ω0 makes the driving voltage chatter (with measurement noise)",
        M("chatter"), None, "V/s", "rises", qualitative="qualitative (Fig. 4c)",
        cause="Chatter: total variation rate of the applied voltage's fast part (above "
        "about {cutoff} Hz)."),
    Row("S2-1", "larger ωc converges faster", M("convergence_time"), None, "s", "falls",
        qualitative="qualitative", cause="{never} stop short of the target in stick-slip "
        "hunting larger than the band, so they count as never converged."),
    Row("S2-2", "larger ωc gives less overshoot", M("overshoot"), None, "%", "falls",
        qualitative="qualitative", cause="{shape}"),
    Row("S2-3", "{label} converges in ≈ {paper}", M("convergence_time", -1), 12.5, "s", "≈",
        cause="Our {label} loop is inside the band from {conv} on, soon after the TD's "
        "{td} transient. The paper's plant evidently lagged its profile far more (its "
        "Table 2 velocities stay well below the TD's, S3-1)."),
    Row("S2-4", "{label} commands a peak of ≈ {paper} (above the {rating} rating)",
        M("max_control", -1), 18.2, "V", "≈", cause="Ours peaks at {peak}."),
    Row("S2-5", "{label} overshoots ≈ {paper}", M("overshoot", 0), 33.0, "%", "≈", tol=0.3,
        cause=_S2_5),
    Row("S2-6", "larger ωc decreases the angular-velocity undulation",
        M("velocity_undulation", scale=DEG), None, "°/s", "falls",
        qualitative="qualitative (Fig. 5d)", cause=_S2_6),
    Row("S3-1", "max velocity rises with r: {first} … {last} °/s (Table 2)",
        M("max_velocity", scale=DEG), _TABLE2[0], "°/s", "≈ each, rises", cause=_S3_1),
    Row("S3-2", "convergence time falls with r, to {last} s from {paper_tail} on (Table 2)",
        M("convergence_time"), _TABLE2[1], "s", "≈ each, falls",
        cause="Ours are {ratio}× shorter: each loop is within the {band_pct} band about "
        "when the TD transient 2√(A/r) ({td}) ends. {fall}"),
    Row("S3-3", "max position tracking error falls with r: {first} … {last}° (Table 2)",
        M("max_tracking_error", scale=DEG, show=("max_profile_error",)), _TABLE2[2], "°",
        "≈ each, falls", cause=_S3_3),
    Row("S3-4", "max control rises with r: {first} … {last} V (Table 2)", M("max_control"),
        _TABLE2[3], "V", "≈ each, rises",
        cause="{n_off} of {n} values are more than {tol} off."),
    Row("S4-1", "PSO lowers the ITAE over the iterations (Fig. 9)", M("pso_history"), None,
        "deg·s²", "falls", qualitative="falls over {iterations} iterations",
        cause="The first swarm already held the best candidate."),
    Row("S4-2", "PSO finds β = {paper}", M("pso_best"), PAPER_GAINS, "", "≈ each",
        cause=_S4_2),
    Row("S4-3", "the paper's tuned ESO gains make a stable observer (implied)",
        M("observer_tests", "proposed"), None, "", "holds", qualitative="not discussed",
        cause=_S4_3),
    Row("S4-4", "the proposed NTSM-ADRC converges in ≈ {paper}",
        M("convergence_time", ("pso",), show=("proposed",)), 0.92, "s", "≈", partial_tol=2.0,
        cause="Within {order}× of the paper's with our PSO gains. With the paper's gains "
        "({conv_p}) the axis hunts around the {band} band (limit cycle, S4-3) before it "
        "enters it for good."),
    Row("S4-5", "the proposed law overshoots more than the conventional one, then settles "
        "fast", M("overshoot", ("proposed", "conventional"), show=("pso",)), None, "%",
        "above", qualitative="qualitative (Fig. 10b)",
        cause="Here the NTSM law climbs to the target in stick-slip steps (Fig. 10a) and "
        "barely overshoots ({ntsm}), while the conventional law's ESO lags the breakaway "
        "and overshoots {conv}. Why the paper's NTSM overshoots more is not identified."),
    Row("S4-6", "the conventional ADRC peaks at ≈ {paper}", M("peak_time", ("conventional",)),
        1.72, "s", "≈", tol=0.2,
        cause="With stiction the axis stops dead at its first peak ({stick}); without, it "
        "keeps creeping upward for a while, which moves the peak later ({slide})."),
    Row("S4-7", "the conventional ADRC converges in ≈ {paper} ({duration} run)",
        M("convergence_time", ("conventional",)), 26.0, "s", "≈",
        cause="Ours slips back into the band after its overshoot within {conv}; the "
        "paper's slow settling again points to a slower plant."),
    Row("S4-8", "steady error {first}° (proposed) vs {last}° (conventional)",
        M("steady_error", ("pso", "conventional"), DEG, show=("proposed",)),
        (1.2e-4, 5.7e-3), "°", "≈ and below", tol=0.5,
        cause="With the gains PSO finds in our model the proposed law ends at {pso}; the "
        "conventional one at {conv}. With the paper's own gains the NTSM law ends at "
        "{prop} (S4-3)."),
    Row("S4-9", "in the beginning the two responses are similar", M("early_difference"),
        None, "", "under", tol=0.1, qualitative="qualitative", cause=_S4_9),
    Row("S4-10", "satisfying performance in the presence of load variation",
        M("load_error", "pso"), None, "", "under", tol=BAND, ceiling="partly",
        qualitative="qualitative; the load is not specified",
        cause="Our check: a {torque} N·m load step at t = {at}. Every law holds the axis "
        "within {worst} of the step, the PSO-tuned NTSM law within {pso}; at most partly, "
        "as the paper does not say what load it tested."),
)
# fmt: on
