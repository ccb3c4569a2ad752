r"""The buckling onset of a stiffness sweep: what it is, its bracket from the sampled orbits, and the rounds of
samples that narrow the bracket to a factor.

**Definition.** Sample $E^*$ values $E_1 < E_2 < \dots$ with their orbit classes (`jaxfiber.analysis.
classify_orbit`). The upper end of the bracket, $E_{hi}$, is the smallest sampled $E^*$ from which every sampled
orbit up to the stiffest is `"rigid_rotation"` (total bond turning below 0.2 rad throughout); the lower end,
$E_{lo}$, is the largest sampled $E^*$ below it (an orbit that bends: springy, S turn or complex). The onset of
buckling lies in $(E_{lo}, E_{hi}]$ and is quoted as $\sqrt{E_{lo}E_{hi}}$ with the bracket ratio
$E_{hi}/E_{lo}$. A non-monotonic sample (a rigid orbit below a bent one) therefore counts as bent-side: the
bracket is the stiffest change of class. When no sampled orbit is rigid the onset lies above the samples
(`"above_samples"`); when all are, below them (`"below_samples"`).

**Refinement.** `next_samples` proposes the next round of `round_size` $E^*$ values: inside a bracket wider than
`target`, geometrically spaced ($E_{lo}(E_{hi}/E_{lo})^{j/(m+1)}$, $j = 1\dots m$, so one round divides the
log-width by $m + 1$); beyond the samples, when the onset is not bracketed, `round_size` values continuing at the
ratio `extend`. A round of fixed size keeps one compiled program per sweep (a vmapped batch of one shape).
`find_onset` runs rounds until the bracket is within `target` or `max_rounds` is reached.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

RIGID = "rigid_rotation"
"""The orbit class on the stiff side of the onset."""
_REL = 1e-9
"""Relative slack of ratio comparisons (grid values are products of floats)."""


@dataclasses.dataclass(frozen=True)
class OnsetBracket:
    """The buckling onset of sampled orbits (module docstring).

    Attributes:
        low: largest sampled $E^*$ below `high` whose orbit bends (None when every sample is rigid).
        high: smallest sampled $E^*$ from which every sample is rigid (None when the stiffest is not rigid).
        low_class: the orbit class at `low` ("" when `low` is None).
    """

    low: float | None
    high: float | None
    low_class: str = ""

    @property
    def status(self) -> str:
        """`"bracketed"`, `"above_samples"` (no rigid orbit) or `"below_samples"` (all rigid)."""
        if self.high is None:
            return "above_samples"
        return "below_samples" if self.low is None else "bracketed"

    @property
    def ratio(self) -> float:
        """$E_{hi}/E_{lo}$ (dimensionless; inf when not bracketed)."""
        return self.high / self.low if self.status == "bracketed" else math.inf

    @property
    def estimate(self) -> float:
        """$\\sqrt{E_{lo}E_{hi}}$, the onset quoted (nan when not bracketed)."""
        return math.sqrt(self.low * self.high) if self.status == "bracketed" else math.nan


def onset_bracket(stiffnesses: Sequence[float], classes: Sequence[str]) -> OnsetBracket:
    """The onset bracket of sampled `stiffnesses` ($E^*$, any order, distinct) and their orbit `classes`."""
    if len(stiffnesses) != len(classes):
        raise ValueError(f"{len(stiffnesses)} stiffnesses but {len(classes)} orbit classes.")
    if not stiffnesses:
        raise ValueError("The onset needs at least one sampled stiffness.")
    pairs = sorted(zip((float(e) for e in stiffnesses), classes, strict=True))
    high = None
    for e, c in reversed(pairs):
        if c != RIGID:
            low = (e, c)
            break
        high = e
    else:
        return OnsetBracket(None, high)
    return OnsetBracket(low[0], high, low[1])


def next_samples(
    bracket: OnsetBracket, sampled: Sequence[float], *, target: float, round_size: int, extend: float
) -> list[float]:
    """The next round of $E^*$ values (module docstring); `[]` when the bracket is within `target` (a ratio > 1).

    `sampled`: every $E^*$ run so far; `extend`: the ratio (> 1) between values beyond the samples."""
    if not target > 1 or not extend > 1:
        raise ValueError(f"`target` and `extend` must be ratios > 1, got {target!r} and {extend!r}.")
    if round_size < 1:
        raise ValueError(f"`round_size` must be ≥ 1, got {round_size!r}.")
    if bracket.status == "above_samples":
        top = max(sampled)
        return [top * extend**j for j in range(1, round_size + 1)]
    if bracket.status == "below_samples":
        bottom = min(sampled)
        return [bottom / extend**j for j in range(round_size, 0, -1)]
    if bracket.ratio <= target * (1 + _REL):
        return []
    lo, width = math.log(bracket.low), math.log(bracket.ratio)
    return [math.exp(lo + width * j / (round_size + 1)) for j in range(1, round_size + 1)]


def find_onset(
    run_round: Callable[[list[float]], Sequence[str]],
    first: Sequence[float],
    *,
    target: float,
    round_size: int,
    extend: float,
    max_rounds: int,
) -> tuple[OnsetBracket, int]:
    """Run rounds of samples until the onset is bracketed within `target` (or `max_rounds` rounds ran).

    `run_round(stiffnesses)` runs one round and returns its orbit classes; `first` is the first round.
    Returns `(bracket, rounds)`. With `target=None` only `first` runs."""
    sampled, classes = list(first), list(run_round(list(first)))
    rounds = 1
    bracket = onset_bracket(sampled, classes)
    while target is not None and rounds < max_rounds:
        new = next_samples(bracket, sampled, target=target, round_size=round_size, extend=extend)
        if not new:
            break
        classes += list(run_round(new))
        sampled += new
        rounds += 1
        bracket = onset_bracket(sampled, classes)
    return bracket, rounds
