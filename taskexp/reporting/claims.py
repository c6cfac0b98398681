"""The thesis' qualitative claims as checks against the results database (``taskexp report --table claims``).

Each claim is one small function registered with :func:`claim`: the environment it is about,
the claim in one sentence, its source (section, line of the thesis text file, quoted phrase;
line numbers as in ``shared/reference/thesis_ch5_spec.md`` §7) and the statistic that decides
it. The function returns a verdict: ``confirmed``, ``refuted``, ``undecided`` (the data meet
the seed rule but the tests decide neither way: more seeds would) or ``not enough data`` (with
what is missing: which cells, how many seeds). Adding a claim is adding one function.

Notation: ``p`` is always the Jacobian power (``p = 0``); a test's p-value is written
``p-value``.

Ordering claims ("A above B at every Std") are decided pair by pair with one-sided tests at
α = 0.05 (Welch's t-test for means, Boschloo's exact test for success rates; entropy rows by
Welch's test from their mean, 95 % half-width and number of configurations):

* a strict claim (A > B) holds for a pair when A > B is significant; a non-strict one (A ≥ B)
  when A's estimate is at least B's; a pair refutes the claim when B > A is significant;
* the claim is **refuted** if any pair refutes it, **confirmed** if every pair holds (and there is
  at least one), **not enough data** where cells are missing or have fewer than 5 seeds, and
  otherwise **undecided**: every cell meets the seed rule, but some differences are within the
  noise (more seeds would decide them).

A claim of sameness ("comparable final performances") is confirmed only by an equivalence test
(TOST against a stated margin, as the table verdicts: :mod:`taskexp.reporting.verdicts`), never
by a test that merely fails to reject.

Learning claims read the run groups a report would show (:mod:`taskexp.reporting.runs`);
entropy claims read local and global measurements at the thesis' norm scaling (``mean``), one
series of configurations per scope (:attr:`ClaimData.entropy`).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
import pandas as pd

from taskexp.errors import TaskexpError
from taskexp.reporting.methods import Cell
from taskexp.reporting.render import Report
from taskexp.reporting.runs import RUN_COLUMNS, Selection, load_runs, select_runs, selection_curves
from taskexp.reporting.thesis import THESIS_TRIALS, thesis_stds, thesis_task
from taskexp.reporting.verdicts import MIN_SEEDS
from taskexp.stats import ALPHA, boschloo, sd_from_ci95, welch_equivalence, welch_from_stats
from taskexp.storage import Database

CONFIRMED, REFUTED, UNDECIDED, NOT_ENOUGH = "confirmed", "refuted", "undecided", "not enough data"
VERDICTS = (CONFIRMED, REFUTED, UNDECIDED, NOT_ENOUGH)

SAME_MARGIN = 0.10
"""“Comparable” final performances: equivalent within this fraction of the best mean compared (TOST): a
scale of the task's performances that does not shrink to nothing where one of them is near zero."""

SATURATION = 0.25
"""“Only marginal” entropy gain above 90 % NSR: below this fraction of the gain from 0 to 90 %."""
OVERTAKE_WINDOW = (0.5e6, 1.0e6)
"""Steps within which “after 0.75 million training steps” counts as confirmed."""
SMOOTHING = 10
"""Updates in the moving average of a mean training curve before crossings are read."""


# --- data --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Side:
    """One side of a comparison: a cell's runs or an entropy row, as mean, sd and n."""

    name: str
    mean: float
    sd: float
    n: int
    success: bool = False

    @classmethod
    def of_runs(cls, name: str, values: np.ndarray, success: bool = False) -> Side:
        values = np.asarray(values, dtype=float)
        sd = float(values.std(ddof=1)) if values.size > 1 else float("nan")
        return cls(name, float(values.mean()) if values.size else float("nan"), sd, values.size, success)

    @classmethod
    def of_entropy(cls, name: str, record: dict) -> Side:
        return cls(name, record["entropy"], sd_from_ci95(record["ci95"], record["configs"]), record["configs"])

    def p_above(self, other: Side) -> float:
        """One-sided p-value of ``self > other``."""
        if self.success:
            return boschloo(round(self.mean * self.n), self.n, round(other.mean * other.n), other.n,
                            "greater").p_value
        return welch_from_stats(self.mean, self.sd, self.n, other.mean, other.sd, other.n, "greater").p_value

    def __str__(self) -> str:
        value = f"{100 * self.mean:.0f} %" if self.success else f"{self.mean:.3g}"
        return f"{self.name} {value} [{self.n}]"


@dataclass
class ClaimData:
    """What the claims of one environment read: its runs and its entropy measurements."""

    env: str
    databases: list[Database]
    mode: str = "stochastic"
    filters: dict | None = None
    physics: str | None = None
    """The engine whose cells the claims compare (as :attr:`Cell.physics`): runs on different engines are
    never pooled or compared with each other."""

    @cached_property
    def _runs(self) -> tuple[Database, Selection] | None:
        found = [(db, runs) for db in self.databases if not (runs := load_runs(db, self.env, self.mode)).empty]
        if len(found) > 1:
            raise TaskexpError(f"runs of {self.env} are in several databases ({', '.join(db.url for db, _ in found)}); "
                               f"give the one to check")
        return (found[0][0], select_runs(found[0][1], **(self.filters or {}))) if found else None

    @property
    def selection(self) -> Selection:
        return self._runs[1] if self._runs else Selection(pd.DataFrame(columns=RUN_COLUMNS))

    @property
    def engines(self) -> list[str | None]:
        """The physics engines of the selected runs (:attr:`Cell.physics`; ``None``: PyBullet), default first."""
        return sorted({cell.physics for cell in self.selection.cells}, key=lambda e: (e is not None, e or ""))

    def on_engine(self, physics: str | None) -> ClaimData:
        """The same data, its claims comparing the cells of ``physics``. What is already read (the runs, curves,
        bias rows and entropy rows, none of which depends on the engine) is shared, not read again."""
        other = replace(self, physics=physics)
        other.__dict__.update({name: value for name, value in self.__dict__.items() if name in _READ_ONCE})
        return other

    def values(self, cell: Cell, column: str) -> np.ndarray:
        return self.selection.values(cell, column)

    def cells(self, **coordinates) -> list[Cell]:
        """Selected cells of :attr:`physics` whose coordinates (method, nsr, bias_init) are as given."""
        return self.selection.matching(lambda c: c.physics == self.physics
                                       and all(getattr(c, k) == v for k, v in coordinates.items()))

    @cached_property
    def train_curves(self) -> pd.DataFrame:
        return selection_curves(self._runs[0], self._runs[1], "train_curve") if self._runs else pd.DataFrame()

    @cached_property
    def bias_rows(self) -> dict[int, dict]:
        """The ``bias`` rows of the selected TSB runs, by job id (format in ``docs/tsb.md``)."""
        if not self._runs:
            return {}
        db, selection = self._runs
        chosen = set(selection.runs["job_id"])
        return {job.id: result.data for job, result in db.latest_results("train", "bias", env=self.env)
                if job.id in chosen}

    @cached_property
    def entropy(self) -> list[dict]:
        """Entropy rows of ``env`` at the thesis' norm scaling (``mean``; joint and TAAS rows have none),
        one measurement series per scope: the rows of the (C, S, seed) with the most rows (then the
        most configurations), so that every comparison is made at the same configurations."""
        from taskexp.reporting.entropy_table import one_series, stored_entropy_records

        return one_series([r for db in self.databases for r in stored_entropy_records(db, self.env)
                           if r["norm_scaling"] in (None, "mean")])


#: The cached reads of :class:`ClaimData` that :meth:`ClaimData.on_engine` shares.
_READ_ONCE = ("_runs", "train_curves", "bias_rows", "entropy")


@dataclass(frozen=True)
class Outcome:
    verdict: str
    detail: str


Check = Callable[[ClaimData], Outcome]


@dataclass(frozen=True)
class Claim:
    env: str
    text: str
    source: str
    statistic: str
    check: Check


CLAIMS: list[Claim] = []


def claim(env: str, text: str, source: str, statistic: str) -> Callable[[Check], Check]:
    """Register the decorated function as the check of a claim of the thesis about ``env``."""
    def register(check: Check) -> Check:
        CLAIMS.append(Claim(env, text, source, statistic, check))
        return check
    return register


# --- deciding ----------------------------------------------------------------------------------


def judge_pairs(pairs: Sequence[tuple[str, Side | None, Side | None]], strict: bool = True,
                nothing: str = "no cells to compare") -> Outcome:
    """Decide "first side above second side" over all pairs (module docstring). A pair with a side
    missing or under :data:`MIN_SEEDS` runs counts as missing data."""
    held, refuting, open_, missing = [], [], [], []
    for label, a, b in pairs:
        if a is None or b is None or min(a.n, b.n) < MIN_SEEDS:
            sides = " vs ".join("no data" if s is None else f"{s.name} n = {s.n}" for s in (a, b))
            missing.append(f"{label}: {sides} (need n ≥ {MIN_SEEDS})")
            continue
        p_claim, p_reverse = a.p_above(b), b.p_above(a)
        text = f"{label}: {a} vs {b}"
        if p_reverse < ALPHA:
            refuting.append(f"{text}, reverse p-value = {p_reverse:.2g}")
        elif (p_claim < ALPHA) if strict else (a.mean >= b.mean):
            held.append((p_claim, f"{text}, p-value = {p_claim:.2g}"))
        else:
            open_.append(f"{text}, p-value = {p_claim:.2g} (within noise)")
    if refuting:
        return Outcome(REFUTED, f"refuted by {len(refuting)} of {len(pairs)} comparisons: " + "; ".join(refuting[:4]))
    if not pairs:
        return Outcome(NOT_ENOUGH, nothing)
    if held and not (open_ or missing):
        weakest = max(held)[1]
        return Outcome(CONFIRMED, f"holds in all {len(held)} comparisons; weakest: {weakest}")
    parts = [f"holds in {len(held)} of {len(pairs)} comparisons"]
    parts += [f"undecided: {'; '.join(open_[:3])}"] if open_ else []
    parts += [f"missing: {'; '.join(missing[:4])}" + (" ..." if len(missing) > 4 else "")] if missing else []
    return Outcome(NOT_ENOUGH if missing else UNDECIDED, "; ".join(parts))


def _nsr_side(data: ClaimData, std: float, nsr: float, column: str, success: bool) -> Side | None:
    cell = Cell.of("taas", std, physics=data.physics, nsr=nsr)
    values = data.values(cell, column)
    return Side.of_runs(f"NSR {nsr:g} %", values, success) if values.size else None


def _taas_stds(data: ClaimData) -> list[float]:
    return sorted({c.std for c in data.cells(method="taas") if c.std is not None}, reverse=True)


def nsr_pairs(data: ClaimData, above: float, below: float, column: str, success: bool = False
              ) -> list[tuple[str, Side | None, Side | None]]:
    """At every Std with TAAS runs: (NSR ``above`` side, NSR ``below`` side)."""
    return [(f"Std {std:g}", _nsr_side(data, std, above, column, success), _nsr_side(data, std, below, column, success))
            for std in _taas_stds(data)]


def _no_runs(data: ClaimData, what: str) -> str:
    stds = ", ".join(f"{s:g}" for s in thesis_stds(data.env))
    return f"no {what} runs of {data.env}" + (f" (the thesis' Stds: {stds})" if stds else "")


def _entropy_name(record: dict) -> str:
    if record["method"] == "joint":
        return "joint"
    return f"p = {record['power']:g}" if record["method"] == "jacobian" else f"NSR {record['nsr']:g} %"


def _entropy_side(data: ClaimData, scope: str, method: str, norm: float, power=None, nsr=None) -> Side | None:
    for record in data.entropy:
        if (record["scope"], record["method"], record["norm"]) == (scope, method, norm) and \
                record["power"] == power and record["nsr"] == nsr:
            return Side.of_entropy(_entropy_name(record), record)
    return None


# --- planar reaching (thesis §4.6) --------------------------------------------------------------


def _above_all(data: ClaimData, norms: set[float] | None, others) -> Outcome:
    """p = 0 against every local row ``others(record)`` selects, at each E‖u‖² (of ``norms``, if given)."""
    local = [r for r in data.entropy if r["scope"] == "local" and r["method"] in ("joint", "jacobian")
             and (norms is None or r["norm"] in norms)]
    pairs = []
    for norm in sorted({r["norm"] for r in local}):
        p0 = _entropy_side(data, "local", "jacobian", norm, power=0.0)
        pairs += [(f"E‖u‖² = {norm:g}", p0, Side.of_entropy(_entropy_name(r), r)) for r in local
                  if r["norm"] == norm and r["power"] != 0.0 and others(r)]
    return judge_pairs(pairs, nothing="no local entropy rows at norm scaling mean; run `taskexp entropy --power "
                                      "-1,0,1 --norm 0.1..2:0.1`")


@claim("planar-reach", "p = 0 has the highest local entropy of joint sampling and p = −1, 0, 1 at every action norm",
       "§4.6.1, L771: “the green p = 0 line shows the highest local entropy for all reported action norms” (Fig. 4.5)",
       "one-sided Welch t-test (from each row's mean, 95 % half-width and C configurations) of p = 0 above joint, "
       "p = −1 and p = 1 at each E‖u‖², local, norm scaling mean")
def power_zero_maximises_local_entropy(data: ClaimData) -> Outcome:
    return _above_all(data, None, lambda r: r["method"] == "joint" or r["power"] in (-1.0, 1.0))


@claim("planar-reach", "local entropy peaks at p = 0 over the powers measured (E‖u‖² = 0.5)",
       "§4.6.1, L773: “In accordance with the maximum entropy derivation, the peak is at p = 0” (Fig. 4.6)",
       "one-sided Welch t-test of p = 0 above every other stored power at E‖u‖² = 0.5, local, norm scaling mean")
def power_zero_is_the_peak(data: ClaimData) -> Outcome:
    return _above_all(data, {0.5}, lambda r: r["method"] == "jacobian")


@claim("planar-reach", "the Jacobian inverse method (p = −1) has lower local entropy than joint-space sampling",
       "§4.6.1, L771: “The Jacobian inverse method performs slightly worse than joint exploration”",
       "one-sided Welch t-test of joint above p = −1 at each E‖u‖², local, norm scaling mean")
def inverse_below_joint(data: ClaimData) -> Outcome:
    norms = sorted({r["norm"] for r in data.entropy if r["scope"] == "local" and r["power"] == -1.0})
    pairs = [(f"E‖u‖² = {norm:g}", _entropy_side(data, "local", "joint", norm),
              _entropy_side(data, "local", "jacobian", norm, power=-1.0)) for norm in norms]
    return judge_pairs(pairs, nothing="no local p = −1 rows at norm scaling mean; run `taskexp entropy --power -1,0,1`")


def _nsr_rows(data: ClaimData, scope: str) -> dict[float, dict]:
    """TAAS rows of ``scope`` by NSR, at the E‖u‖² with the most NSR levels (then the largest)."""
    rows = [r for r in data.entropy if r["method"] == "taas" and r["scope"] == scope]
    if not rows:
        return {}
    norm = max({r["norm"] for r in rows}, key=lambda n: (sum(r["norm"] == n for r in rows), n))
    return {r["nsr"]: r for r in rows if r["norm"] == norm}


@claim("planar-reach", "local and global task-space entropy grow with NSR (up to 90 %)",
       "§4.6.2, L823: “the task space entropy is larger for a stronger NSR”",
       "one-sided Welch t-test of each stored NSR ≤ 90 % above the next lower one, local and global")
def nsr_raises_entropy(data: ClaimData) -> Outcome:
    pairs: list[tuple[str, Side | None, Side | None]] = []
    for scope in ("local", "global"):
        rows = _nsr_rows(data, scope)
        levels = sorted(nsr for nsr in rows if nsr <= 90)
        pairs += [(scope, Side.of_entropy(_entropy_name(rows[hi]), rows[hi]),
                   Side.of_entropy(_entropy_name(rows[lo]), rows[lo])) for lo, hi in itertools.pairwise(levels)]
        if len(levels) < 2:
            pairs.append((f"{scope}: NSR levels ≤ 90 % stored: {levels or 'none'}", None, None))
    return judge_pairs(pairs)


@claim("planar-reach", "the entropy gain above 90 % NSR is marginal",
       "§4.6.2, L823: “However, the entropy gain for NSR over 90 % is only marginal”",
       f"(H(100 %) − H(90 %)) / |H(90 %) − H(0 %)| per scope; marginal: below {SATURATION:g}")
def nsr_saturates(data: ClaimData) -> Outcome:
    ratios, missing = [], []
    for scope in ("local", "global"):
        rows = _nsr_rows(data, scope)
        if not {0.0, 90.0, 100.0} <= set(rows):
            missing.append(f"{scope}: needs NSR 0, 90 and 100 %, stored {sorted(rows) or 'none'}")
            continue
        h = {nsr: rows[nsr]["entropy"] for nsr in (0.0, 90.0, 100.0)}
        gain_below, gain_above = abs(h[90.0] - h[0.0]), h[100.0] - h[90.0]
        ratios.append((scope, gain_above / gain_below if gain_below else np.inf * np.sign(gain_above), h))
    detail = "; ".join(f"{scope}: H = {h[0.0]:.3f} / {h[90.0]:.3f} / {h[100.0]:.3f} at 0 / 90 / 100 %, "
                       f"ratio {ratio:.2f}" for scope, ratio, h in ratios)
    if any(ratio >= SATURATION for _, ratio, _ in ratios):
        return Outcome(REFUTED, detail)
    if missing:
        return Outcome(NOT_ENOUGH, "; ".join([detail, *missing]) if detail else "; ".join(missing))
    return Outcome(CONFIRMED, detail)


@claim("planar-reach", "50 % and 100 % NSR reach at least the success rate of 0 % NSR at every Std",
       "§4.6.3, L835: “50 % NSR and 100 % NSR lead to the same number or more successful trials for all Std "
       "values compared to joint space exploration”",
       "success rates per Std; refuted where 0 % is above (one-sided Boschloo exact test)")
def nsr_success_at_least_joint(data: ClaimData) -> Outcome:
    pairs = nsr_pairs(data, 50.0, 0.0, "success", True) + nsr_pairs(data, 100.0, 0.0, "success", True)
    return judge_pairs(pairs, strict=False, nothing=_no_runs(data, "TAAS"))


def _does_not_learn(data: ClaimData) -> Outcome:
    found = [(f"Std {std:g}", _nsr_side(data, std, 99.9, "success", True)) for std in _taas_stds(data)]
    sides = [(label, side) for label, side in found if side is not None]
    if not sides:
        return Outcome(NOT_ENOUGH, _no_runs(data, "NSR 99.9 %"))
    counts = "; ".join(f"{label}: {round(s.mean * s.n)} of {s.n} successful" for label, s in sides)
    if any(s.mean > 0 for _, s in sides):
        return Outcome(REFUTED, counts)
    if any(s.n < MIN_SEEDS for _, s in sides):
        return Outcome(NOT_ENOUGH, f"{counts} (need {MIN_SEEDS} seeds per Std)")
    return Outcome(CONFIRMED, counts)


claim("planar-reach", "99.9 % NSR does not learn the task at any Std",
      "§4.6.3, L835: “with 99.9 % NSR, the agent is not able to learn the task successfully independent of the "
      "Std level”",
      "successful runs at NSR 99.9 % per Std: confirmed if none, refuted if any")(_does_not_learn)


@claim("planar-reach", "90 % NSR performs below 50 % and 100 % NSR at every Std",
       "§4.6.3, L863: “the average performances of the 90 % NSR runs are always below the performances of the "
       "50 % NSR runs and 100 % runs”",
       "one-sided Welch t-test of the performance (discounted return) of 50 % and of 100 % above 90 % per Std")
def nsr90_performs_below(data: ClaimData) -> Outcome:
    pairs = nsr_pairs(data, 50.0, 90.0, "performance") + nsr_pairs(data, 100.0, 90.0, "performance")
    return judge_pairs(pairs, nothing=_no_runs(data, "TAAS"))


@claim("planar-reach", "50 % and 90 % NSR lower the final action norm below 0 % NSR",
       "§4.6.3, L865: “A NSR of 50% or 90% reduces the final action norm compared to 0% NSR”",
       "one-sided Welch t-test of the RMS action norm of 0 % above 50 % and above 90 % per Std")
def nsr_lowers_action_norm(data: ClaimData) -> Outcome:
    pairs = nsr_pairs(data, 0.0, 50.0, "rms_action_norm") + nsr_pairs(data, 0.0, 90.0, "rms_action_norm")
    return judge_pairs(pairs, nothing=_no_runs(data, "TAAS"))


def _raised_norms(data: ClaimData) -> Outcome:
    pairs = [pair for other in (0.0, 50.0, 90.0) for pair in nsr_pairs(data, 100.0, other, "rms_action_norm")]
    return judge_pairs(pairs, nothing=_no_runs(data, "TAAS"))


claim("planar-reach", "100 % NSR has raised action norms (above 0, 50 and 90 % NSR)",
      "§4.6.3, L865: “For 100 % NSR and the not learning 99.9 % NSR, we observe higher values and higher "
      "uncertainties compared to most other trials”; §4.7, L911",
      "one-sided Welch t-test of the RMS action norm of 100 % above 0, 50 and 90 % per Std")(_raised_norms)


# --- TIAGo reaching (thesis §4.6.3) --------------------------------------------------------------


#: The success probability at which 25 trials all succeed as often as not (0.5 ** (1/25) = 0.973).
ALL_SUCCESS_RATE = 0.5 ** (1 / THESIS_TRIALS)


@claim("tiago-reach", "no success rate reaches 100 %",
       "§4.6.3, L871: “none of the success rates in Table 4.4 reaches 100 %”",
       f"per TAAS cell with at least {MIN_SEEDS} seeds: one failed seed shows a rate below 100 %; a cell without "
       f"failures refutes only if the exact binomial test rejects a rate ≤ {ALL_SUCCESS_RATE:.3f} (below which "
       f"{THESIS_TRIALS} trials more likely than not include a failure): p-value = {ALL_SUCCESS_RATE:.3f}ⁿ")
def no_full_success(data: ClaimData) -> Outcome:
    """The thesis observed no cell of 25 trials without a failure. A failed seed of ours proves the
    cell's success probability below 1; n successes of n are significant evidence against "a failure
    among 25 trials is likely" only when the p-value ``ALL_SUCCESS_RATE ** n < α`` (n ≥ 109 seeds)."""
    cells = [(c, data.values(c, "success")) for c in data.cells(method="taas")]
    judged = [(c, v) for c, v in cells if v.size >= MIN_SEEDS]
    if not judged:
        return Outcome(NOT_ENOUGH, f"no TAAS cell of {data.env} has {MIN_SEEDS} seeds ({len(cells)} cells stored)")
    full = [(c, ALL_SUCCESS_RATE ** v.size) for c, v in judged if v.all()]
    significant = [f"{c.label}: p-value = {p:.2g}" for c, p in full if p < ALPHA]
    if significant:
        return Outcome(REFUTED, f"no failure in {len(significant)} of {len(judged)} cells, significantly: "
                                f"{'; '.join(significant[:5])}")
    if full:
        return Outcome(UNDECIDED, f"{len(full)} of {len(judged)} cells have no failed seed, within noise: "
                                  + "; ".join(f"{c.label} p-value = {p:.2g}" for c, p in full[:5]))
    best = max(judged, key=lambda item: item[1].mean())
    return Outcome(CONFIRMED, f"all {len(judged)} cells below 100 %; highest {best[0].label}: "
                              f"{100 * best[1].mean():.0f} % [{best[1].size}]")


claim("tiago-reach", "99.9 % NSR does not learn the task",
      "§4.6.3, L871: “As before, the agents with 99.9 % NSR are not able to learn the task”",
      "successful runs at NSR 99.9 % per Std: confirmed if none, refuted if any")(_does_not_learn)


@claim("tiago-reach", "90 % NSR has lower success rates than 0 %, 50 % and 100 % NSR at every Std",
       "§4.6.3, L899: “the 90 % NSR success rates are all inferior compared to 0 %, 50 %, and 100 % NSR success "
       "rates”", "one-sided Boschloo exact test of 0, 50 and 100 % above 90 % per Std")
def tiago_nsr90_success_below(data: ClaimData) -> Outcome:
    pairs = [pair for other in (0.0, 50.0, 100.0) for pair in nsr_pairs(data, other, 90.0, "success", True)]
    return judge_pairs(pairs, nothing=_no_runs(data, "TAAS"))


@claim("tiago-reach", "90 % NSR has the lowest performance of 0, 50, 90 and 100 % NSR at every Std",
       "§4.7, L913: “when NSR was applied to a stronger degree but below 100 %, we observed decreased performance "
       "measures”; Table 4.5", "one-sided Welch t-test of the performance of 0, 50 and 100 % above 90 % per Std")
def tiago_nsr90_performs_lowest(data: ClaimData) -> Outcome:
    pairs = [pair for other in (0.0, 50.0, 100.0) for pair in nsr_pairs(data, other, 90.0, "performance")]
    return judge_pairs(pairs, nothing=_no_runs(data, "TAAS"))


@claim("tiago-reach", "50 % NSR has a higher success rate than 0 % NSR at every Std",
       "§4.6.3, L899: “For each Std, it outperforms the 0 % NSR baseline”",
       "one-sided Boschloo exact test of 50 % above 0 % per Std")
def tiago_nsr50_beats_joint(data: ClaimData) -> Outcome:
    return judge_pairs(nsr_pairs(data, 50.0, 0.0, "success", True), nothing=_no_runs(data, "TAAS"))


@claim("tiago-reach", "50 % NSR has a lower action norm than 0 % NSR at every Std",
       "§4.6.3, L901: “the 50 % NSR runs consistently lead to a lower root mean squared action norm compared "
       "with 0 % NSR”", "one-sided Welch t-test of the RMS action norm of 0 % above 50 % per Std")
def tiago_nsr50_lowers_norm(data: ClaimData) -> Outcome:
    return judge_pairs(nsr_pairs(data, 0.0, 50.0, "rms_action_norm"), nothing=_no_runs(data, "TAAS"))


claim("tiago-reach", "100 % NSR has raised action norms (above 0, 50 and 90 % NSR)",
      "§4.6.3, L901: “For the 100 % NSR runs, we find the same phenomenon of increased root mean squared action "
      "norms”", "one-sided Welch t-test of the RMS action norm of 100 % above 0, 50 and 90 % per Std")(_raised_norms)


# --- TIAGo shelf (thesis ch. 5) ----------------------------------------------------------------


def _shelf_cell(data: ClaimData, method: str, bias_init: str | None = None) -> list[Cell]:
    return data.cells(method=method, bias_init=bias_init)


def _final(data: ClaimData, method: str, bias_init: str | None = None) -> dict[float | None, Side]:
    """Final (evaluation) performance per Std of a method."""
    name = method if bias_init is None else f"{method} ({bias_init})"
    return {c.std: Side.of_runs(name, data.values(c, "performance")) for c in _shelf_cell(data, method, bias_init)}


def _initial(data: ClaimData, method: str, bias_init: str | None = None) -> dict[float | None, Side]:
    """Performance of the untrained policy per Std: the first ``train_curve`` point (step 0) of every run."""
    curves = data.train_curves
    out = {}
    name = method if bias_init is None else f"{method} ({bias_init})"
    for cell in _shelf_cell(data, method, bias_init):
        points = curves[curves["cell"] == cell] if not curves.empty else curves
        if points.empty or "performance" not in points:
            continue
        first = points.sort_values("step").groupby("seed").first()
        out[cell.std] = Side.of_runs(name, first["performance"].to_numpy(dtype=float))
    return out


def _shelf_pairs(above: dict, below: dict, what: str) -> list[tuple[str, Side | None, Side | None]]:
    return [(f"{what}, Std {std:g}" if std is not None else what, above.get(std), below.get(std))
            for std in sorted(set(above) | set(below), key=lambda s: -(s or 0.0))]


@claim("tiago-shelf", "TSB ends training above both PPO (RL) and RRL",
       "§5.3.1, L1012: “its final performance is significantly better than those of the two baselines”; Fig. 5.4: "
       "“TSB outperforms both baselines by a large margin”",
       "one-sided Welch t-test of the final evaluation performance of TSB (well-informed) above PPO and above RRL")
def tsb_ends_above_baselines(data: ClaimData) -> Outcome:
    tsb = _final(data, "tsb", "well-informed")
    pairs = _shelf_pairs(tsb, _final(data, "ppo"), "vs PPO") + _shelf_pairs(tsb, _final(data, "rrl"), "vs RRL")
    return judge_pairs(pairs, nothing="no tsb (well-informed), ppo or rrl runs of tiago-shelf")


@claim("tiago-shelf", "TSB overtakes RRL after about 0.75 million steps",
       "§5.3.1, L1012: “after 0.75 million training steps, the TSB learning curve surpasses the RRL learning curve”",
       f"last step where the mean train_curve performance of TSB (well-informed, {SMOOTHING}-update moving average) "
       f"crosses above RRL's; confirmed within {OVERTAKE_WINDOW[0] / 1e6:g}–{OVERTAKE_WINDOW[1] / 1e6:g} M steps")
def tsb_overtakes_rrl(data: ClaimData) -> Outcome:
    means = {}
    for method, bias_init in (("tsb", "well-informed"), ("rrl", None)):
        cells = _shelf_cell(data, method, bias_init)
        curves = data.train_curves
        points = curves[curves["cell"].isin(cells)] if not curves.empty else curves
        seeds = points["seed"].nunique() if not points.empty else 0
        if seeds < MIN_SEEDS or "performance" not in points:
            return Outcome(NOT_ENOUGH, f"{method}: train_curve rows of {seeds} seeds (need {MIN_SEEDS})")
        table = points.pivot_table(index="step", columns="seed", values="performance").dropna()
        means[method] = table.mean(axis=1).rolling(SMOOTHING, min_periods=1, center=True).mean()
    joined = pd.concat(means, axis=1, join="inner").dropna()
    # A train_curve point at step s is the update whose rollout covers steps [s, s + Δ): the curves
    # reach the step after their last rollout (1 M for a 1 M-step run, whose last point is at 1 M − Δ).
    covered = 0.0 if joined.empty else joined.index.max() + (np.diff(joined.index).min() if len(joined) > 1 else 0.0)
    if covered < OVERTAKE_WINDOW[1]:
        return Outcome(NOT_ENOUGH, f"common curves cover {covered:,.0f} steps; need {OVERTAKE_WINDOW[1]:,.0f}")
    ahead = (joined["tsb"] > joined["rrl"]).to_numpy()
    steps = joined.index.to_numpy()
    start = f"at step 0 TSB {joined['tsb'].iloc[0]:.1f}, RRL {joined['rrl'].iloc[0]:.1f}"
    if not ahead[-1]:
        return Outcome(REFUTED, f"{start}; at the end ({steps[-1]:,.0f}) TSB {joined['tsb'].iloc[-1]:.1f} is not "
                                f"above RRL {joined['rrl'].iloc[-1]:.1f}")
    behind = np.flatnonzero(~ahead)
    if behind.size == 0:
        return Outcome(REFUTED, f"{start}: TSB is above RRL from the start, it never overtakes")
    crossing = steps[behind[-1] + 1]
    inside = OVERTAKE_WINDOW[0] <= crossing <= OVERTAKE_WINDOW[1]
    return Outcome(CONFIRMED if inside else REFUTED,
                   f"{start}; TSB stays above RRL from step {crossing:,.0f} on (thesis: 750,000)")


@claim("tiago-shelf", "at step 0 the ordering is RL < TSB < RRL",
       "§5.3.1, L1012: “the initial performance of RL is the lowest, and RRL performs the best. The well-informed "
       "initialization ... improves the initial performance compared to the RL baseline but cannot reach the RRL "
       "performance”", "one-sided Welch t-test on the step-0 train_curve performance: TSB above PPO, RRL above TSB")
def initial_ordering(data: ClaimData) -> Outcome:
    tsb = _initial(data, "tsb", "well-informed")
    pairs = _shelf_pairs(tsb, _initial(data, "ppo"), "TSB vs PPO") + \
        _shelf_pairs(_initial(data, "rrl"), tsb, "RRL vs TSB")
    return judge_pairs(pairs, nothing="no train_curve rows of tsb (well-informed), ppo or rrl runs of tiago-shelf")


@claim("tiago-shelf", "TSB is robust to the bias initialisation: shifted and wide reach the final performance of "
       "well-informed", "§5.3.2, L1047: “the initial performance gap diminishes as training progresses, ultimately "
       "resulting in comparable final performances”; Fig. 5.8: “All initializations perform on par”",
       f"Welch's TOST of the final performance of shifted and of wide against well-informed, margin ± "
       f"{100 * SAME_MARGIN:g} % of the best of the three means: confirmed if both are equivalent, refuted if either "
       "differs (two-sided Welch t-test, p-value < 0.05), else undecided")
def robust_to_bias_init(data: ClaimData) -> Outcome:
    reference = _final(data, "tsb", "well-informed")
    finals = [side.mean for init in ("well-informed", "shifted", "wide") for side in _final(data, "tsb", init).values()
              if side.n]
    scale = max(map(abs, finals), default=0.0)
    lines, verdicts = [], []
    for other in ("shifted", "wide"):
        sides = _final(data, "tsb", other)
        for std in sorted(set(sides) | set(reference) or {None}, key=lambda s: -(s or 0.0)):
            side, base = sides.get(std), reference.get(std)
            if side is None or base is None or min(side.n, base.n) < MIN_SEEDS:
                lines.append(f"{other}: {side.n if side else 0} seeds, well-informed {base.n if base else 0} "
                             f"(need {MIN_SEEDS} each)")
                verdicts.append(NOT_ENOUGH)
                continue
            p = min(1.0, 2 * min(side.p_above(base), base.p_above(side)))
            same = welch_equivalence(base.mean, base.sd, base.n, side.mean, side.sd, side.n,
                                     SAME_MARGIN * scale)
            verdicts.append(REFUTED if p < ALPHA else CONFIRMED if same.holds else UNDECIDED)
            lines.append(f"{side} vs {base}, difference p-value = {p:.2g}, equivalence (± {same.margin:.3g}) "
                         f"TOST p-value = {same.p_value:.2g}")
    verdict = REFUTED if REFUTED in verdicts else NOT_ENOUGH if NOT_ENOUGH in verdicts else \
        CONFIRMED if set(verdicts) == {CONFIRMED} else UNDECIDED
    return Outcome(verdict, "; ".join(lines))


@claim("tiago-shelf", "sub-optimal bias initialisations start lower than the well-informed one",
       "§5.3.2, L1047: “In the beginning, the well-informed initialization results in a higher performance”",
       "one-sided Welch t-test of the step-0 train_curve performance of well-informed above shifted and above wide")
def suboptimal_start_lower(data: ClaimData) -> Outcome:
    reference = _initial(data, "tsb", "well-informed")
    pairs = [pair for other in ("shifted", "wide")
             for pair in _shelf_pairs(reference, _initial(data, "tsb", other), f"vs {other}")]
    return judge_pairs(pairs, nothing="no train_curve rows of tsb runs of tiago-shelf")


def _final_offsets(data: ClaimData, cell: Cell) -> np.ndarray:
    """Per run of ``cell`` with a ``bias`` row: the mean offset ``μ(c) − c`` of its last update's training
    episodes per world axis, shape ``(runs, m)``."""
    rows = [data.bias_rows.get(int(job_id)) for job_id in data.values(cell, "job_id")]
    offsets = [np.mean(np.asarray(row["mean"][-1], dtype=float) - np.asarray(row["goal"][-1], dtype=float), axis=0)
               for row in rows if row and row.get("step")]
    if not offsets:  # no run with a bias row
        return np.empty((0, 0))
    return np.array(offsets).reshape(len(offsets), -1)


@claim("tiago-shelf", "at the end of training the learned bias is offset from the goal along x, more than along y "
       "and z",
       "§5.3.1, L1027: Fig. 5.6: “While at the end of training, the bias tracks the y and z coordinates closely, bias "
       "and target are offset along x”; L1031: “an offset along the x axis in world coordinates”",
       "per TSB (well-informed) run: the mean offset μ(c) − c of the last update's training episodes per world axis "
       "(bias row); one-sided Welch t-test over seeds of its size along x above its size along y and along z")
def bias_offset_along_x(data: ClaimData) -> Outcome:
    pairs: list[tuple[str, Side | None, Side | None]] = []
    for cell in _shelf_cell(data, "tsb", "well-informed"):
        offsets = np.abs(_final_offsets(data, cell))
        if offsets.shape[1] != 3:
            pairs.append((f"Std {cell.std:g}: bias rows of {len(offsets)} runs", None, None))
            continue
        x, y, z = (Side.of_runs(f"size of the {axis} offset [m]", offsets[:, k]) for k, axis in enumerate("xyz"))
        pairs += [(f"Std {cell.std:g}, x vs y", x, y), (f"Std {cell.std:g}, x vs z", x, z)]
    return judge_pairs(pairs, nothing="no tsb (well-informed) runs of tiago-shelf")


# --- the report ----------------------------------------------------------------------------------


def claim_tasks() -> list[str]:
    """The thesis' tasks that have claims registered."""
    return sorted({c.env for c in CLAIMS})


def check_claims(data: ClaimData, task: str | None = None) -> list[dict]:
    """Every registered claim about ``task`` (default: the thesis' task ``data.env`` is a version of), checked
    on ``data``: ``{claim, source, statistic, verdict, detail}``."""
    task = thesis_task(data.env) if task is None else task
    out = []
    for item in (c for c in CLAIMS if c.env == task):
        outcome = item.check(data)
        out.append({"claim": item.text, "source": item.source, "statistic": item.statistic,
                    "verdict": outcome.verdict, "detail": outcome.detail})
    return out


def claims_report(env: str, databases: list[Database], mode: str = "stochastic", claims_of: str | None = None,
                  **filters) -> Report:
    """The claims of ``env`` as a report (one row per claim), read from ``databases``.

    :param claims_of: check the claims the thesis makes about this task instead (e.g. ``tiago-reach``'s
        NSR claims on the runs of ``reach[panda]``: do they carry over to another arm?).
    """
    task = thesis_task(env) if claims_of is None else claims_of
    if task not in claim_tasks():
        what = f"for {env}" if claims_of is None else f"for --claims-of {claims_of}"
        raise TaskexpError(f"no claims of the thesis are registered {what}; choose one of: {', '.join(claim_tasks())}"
                           + ("" if claims_of else " (or check one of them on this task's runs with --claims-of)"))
    data = ClaimData(env, databases, mode, {k: v for k, v in filters.items() if v is not None})
    engines = data.engines or [None]
    records = []
    for engine in engines:  # one set of claims per engine; its name is said only where there are several
        suffix = f" [{engine or 'pybullet'}]" if len(engines) > 1 else ""
        records += [r | {"claim": r["claim"] + suffix} for r in check_claims(data.on_engine(engine), task)]
    frame = pd.DataFrame([{"claim": r["claim"], "verdict": r["verdict"], "detail": r["detail"],
                           "statistic": r["statistic"], "source": r["source"]} for r in records])
    counts = {v: sum(r["verdict"] == v for r in records) for v in VERDICTS}
    notes = [f"{len(records)} claims: " + ", ".join(f"{n} {v}" for v, n in counts.items()),
             f"α = {ALPHA:g}; cells need {MIN_SEEDS} seeds; databases: {', '.join(db.url for db in databases)}",
             *data.selection.notes]
    about = "the thesis' claims" if task == thesis_task(env) else f"the thesis' claims about {task}"
    title = f"{env}: {about} checked against our results ({mode} evaluation)"
    return Report(frame, records, title, notes, footnote_columns=("statistic", "source"))
