"""The paper's findings, each checked against summary CSVs: what densus measured, and a verdict.

Each finding is one statement of the seed paper (Mari, "Shear thickening of suspensions of
dimeric particles", section named in `Finding.section`), turned into a test on steady-state
means and their standard errors. A comparison counts only when the two values differ by more
than `SIGNIFICANCE` combined standard errors; otherwise it cannot decide. Verdicts:

- reproduced: every decidable comparison goes the paper's way, and there is at least one;
- not reproduced: a comparison that the data decide goes against the paper;
- partly: some parts reproduced, the others undecided (the reason says which);
- not decidable: the points exist but the differences are within the error bars;
- not run: the state points the finding needs are not in the CSVs.

A verdict that rests on a point with one run whose blocking error bar has not converged (the
series is short for its correlation time, so the error bar may be too small) is marked
"(provisional)": more seeds or longer runs settle it.

Only finished runs count (status completed, or jammed: docs/physics/jamming_detection.md); a
run still going or stopped part-way is left out. Rows are filtered to stress-controlled runs at
one friction coefficient (the paper's μ_p = 0.5 unless `friction` is given), dimers of one bond
model (the paper's springs unless `bond` is given), with each dimer bond's stress counted once
(runs with the reference code's compat.dimer_stress_double_count are another model and are left
out); several runs of one state point (seeds) are averaged, with
the larger of the spread over seeds and the propagated single-run errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from .fits import fit_jamming, fit_mu_J
from .tables import alpha as row_alpha
from .tables import jammed, number

SIGNIFICANCE = 2.0  # combined standard errors a difference must exceed to decide
PAPER_FRICTION = 0.5
PAPER_BOND = "spring"
REPRODUCED, NOT_REPRODUCED, PARTLY, UNDECIDED, NOT_RUN = (
    "reproduced", "not reproduced", "partly", "not decidable", "not run")


@dataclass(frozen=True)
class Estimate:
    """A steady-state mean and its standard error. settled: the error comes from several seeds
    or from single-run error bars whose blocking analysis converged; otherwise it may be too
    small (a series short for its correlation time) and a verdict resting on it is provisional."""

    value: float
    err: float
    settled: bool = True

    def __str__(self) -> str:
        return _fmt(self.value, self.err)


def _fmt(value: float, err: float) -> str:
    if not math.isfinite(err) or err <= 0:
        return f"{value:.3g}"
    digits = max(0, 1 - int(math.floor(math.log10(err))))  # two significant digits of the error
    return f"{value:.{digits}f} ± {err:.{digits}f}"


def z_score(a: Estimate, b: Estimate) -> float:
    """(a − b) in units of the combined standard error (±inf for exact, distinct values)."""
    e = math.hypot(a.err, b.err) if math.isfinite(a.err) and math.isfinite(b.err) else math.nan
    d = a.value - b.value
    if not math.isfinite(e):
        return math.nan
    if e == 0:
        return math.copysign(math.inf, d) if d != 0 else 0.0
    return d / e


@dataclass
class Point:
    """All runs of one state point (α, φ, τ/σ_r) that passed the filter."""

    rows: list
    n_jammed: int = 0

    def estimate(self, name: str) -> Optional[Estimate]:
        means = np.array([number(r.get(f"{name}_mean")) for r in self.rows])
        errs = np.array([number(r.get(f"{name}_err")) for r in self.rows])
        ok = np.isfinite(means)
        if not ok.any():
            return None
        means, errs = means[ok], errs[ok]
        rows = [r for r, keep in zip(self.rows, ok) if keep]
        n = means.size
        propagated = math.sqrt(float(np.sum(np.where(np.isfinite(errs), errs, 0.0) ** 2))) / n
        if not np.isfinite(errs).all():
            propagated = math.nan
        spread = float(np.std(means, ddof=1) / math.sqrt(n)) if n > 1 else 0.0
        converged = all(r.get(f"{name}_converged") in ("1", 1, True) for r in rows)
        return Estimate(float(means.mean()), max(propagated, spread), settled=n > 1 or converged)

    def largest(self, column: str) -> Optional[float]:
        values = [number(r.get(column)) for r in self.rows]
        values = [v for v in values if math.isfinite(v)]
        return max(values) if values else None


def _key(value: float) -> float:
    return round(float(value), 6)


class Table:
    """Summary rows indexed by state point: (α, φ, τ/σ_r) -> Point."""

    def __init__(self, rows, friction: float = PAPER_FRICTION, bond: str = PAPER_BOND):
        self.points: dict = {}
        self.ignored = 0
        self.unfinished = []  # runs still going or stopped part-way: their averages are not final
        self.unsettled: set = set()  # points read with an unconverged single-run error bar
        # Runs of one point with the same seed start from the same configuration (a point run on
        # the CPU and again on the GPU): they are one realisation, not two seeds, and their
        # trajectories stay close (at τ/σ_r = 0.2 the CPU and H100 runs of a seed agree in η_r
        # to six digits after 10 strain units). One of them counts: the longest steady series.
        self.duplicates = []  # the runs left out as repeats of a seed
        rows = self._one_run_per_seed(rows)
        for row in rows:
            if row.get("status") not in ("completed", "jammed"):
                self.unfinished.append(row.get("run", "?"))
                continue
            other_bond = row.get("particles.shape") == "dimer" and (row.get("dimer.bond") or bond) != bond
            if other_bond or str(row.get("compat.dimer_stress_double_count", "")).lower() in ("true", "1") \
                    or row.get("control.mode", "stress") != "stress" or not math.isclose(
                    number(row.get("contact.friction")), friction, abs_tol=1e-9):
                self.ignored += 1
                continue
            key = (_key(row_alpha(row)), _key(number(row.get("particles.phi"))),
                   _key(number(row.get("control.value"))))
            point = self.points.setdefault(key, Point([]))
            if jammed(row):
                point.n_jammed += 1
            else:
                point.rows.append(row)

    def _one_run_per_seed(self, rows) -> list:
        chosen: dict = {}  # (alpha, phi, tau, bond, seed) -> index into kept
        kept = []
        for row in rows:
            seed = str(row.get("particles.seed", "")).strip()
            if not seed or row.get("status") not in ("completed", "jammed"):
                kept.append(row)  # an unknown seed is taken as its own
                continue
            key = (_key(row_alpha(row)), _key(number(row.get("particles.phi"))),
                   _key(number(row.get("control.value"))), row.get("dimer.bond") or "",
                   str(row.get("compat.dimer_stress_double_count", "")), row.get("contact.friction"),
                   row.get("control.mode"), seed)
            if key not in chosen:
                chosen[key] = len(kept)
                kept.append(row)
                continue
            previous = kept[chosen[key]]
            steady = lambda r: number(r.get("n_steady"))  # noqa: E731
            longer = steady(row) > steady(previous)
            self.duplicates.append((previous if longer else row).get("run", "?"))
            if longer:
                kept[chosen[key]] = row
        return kept

    def get(self, alpha: float, phi: float, tau: float, name: str) -> Optional[Estimate]:
        point = self.points.get((_key(alpha), _key(phi), _key(tau)))
        estimate = point.estimate(name) if point else None
        if estimate is not None and not estimate.settled:
            self.unsettled.add((alpha, phi, tau))
        return estimate

    def is_jammed(self, alpha: float, phi: float, tau: float) -> bool:
        point = self.points.get((_key(alpha), _key(phi), _key(tau)))
        return bool(point and point.n_jammed and not point.rows)

    def alphas(self) -> list:
        return sorted({k[0] for k in self.points})

    def phis(self, alpha: float) -> list:
        return sorted({k[1] for k in self.points if k[0] == _key(alpha)})

    def taus(self, alpha: float, phi: float) -> list:
        return sorted({k[2] for k, p in self.points.items()
                       if k[0] == _key(alpha) and k[1] == _key(phi) and p.rows})

    def curve(self, alpha: float, phi: float, name: str) -> list:
        """[(τ, Estimate)] in order of τ, points without the observable left out."""
        out = []
        for tau in self.taus(alpha, phi):
            e = self.get(alpha, phi, tau, name)
            if e is not None:
                out.append((tau, e))
        return out


@dataclass
class Outcome:
    measured: str
    verdict: str
    reason: str


@dataclass
class Checks:
    """Comparisons that make up one verdict: each passed (paper's way), failed, or undecided."""

    passed: list = field(default_factory=list)
    failed: list = field(default_factory=list)
    undecided: list = field(default_factory=list)
    missing: list = field(default_factory=list)  # parts of the statement whose points are not run

    def compare(self, label: str, z: float, expect_positive: bool = True) -> None:
        """A difference (as its z score) that the paper says is positive (or negative)."""
        if not math.isfinite(z) and not math.isinf(z):
            self.undecided.append(f"{label}: no error bar")
        elif abs(z) < SIGNIFICANCE:
            self.undecided.append(f"{label}: within {SIGNIFICANCE:g}σ")
        elif (z > 0) == expect_positive:
            self.passed.append(label)
        else:
            self.failed.append(label)

    def record(self, label: str, agrees: bool, why_not: str = "") -> None:
        """A yes/no observation (no error bar to weigh): agrees with the paper or not."""
        if agrees:
            self.passed.append(label)
        else:
            self.failed.append(f"{label} {why_not}".strip())

    def verdict(self) -> tuple:
        if self.failed:
            return NOT_REPRODUCED, "against the paper: " + "; ".join(self.failed) + (
                f"; with the paper: {'; '.join(self.passed)}" if self.passed else "")
        if not self.passed:
            if not self.undecided:
                return NOT_RUN, ("not run: " + "; ".join(self.missing)) if self.missing \
                    else "no comparison possible"
            return UNDECIDED, "; ".join(self.undecided)
        if self.undecided or self.missing:
            return PARTLY, "; ".join(
                ([f"undecided: {'; '.join(self.undecided)}"] if self.undecided else [])
                + ([f"not run: {'; '.join(self.missing)}"] if self.missing else []))
        return REPRODUCED, f"{len(self.passed)} comparison(s), each beyond {SIGNIFICANCE:g}σ"


def _outcome(measured: list, checks: Checks, missing: str) -> Outcome:
    if not measured:
        return Outcome("—", NOT_RUN, missing)
    verdict, reason = checks.verdict()
    return Outcome("; ".join(measured), verdict, reason)


def _a(alpha: float) -> str:
    return "spheres" if alpha == 1.0 else f"α = {alpha:g}"


PHI_REF = 0.50  # the volume fraction of the paper's α and normal-stress comparisons
TAU_LOW, TAU_HIGH = 0.2, 100.0  # its frictionless and frictional states (Fig. 4)
DIMER_ALPHAS = (1.1, 1.2, 1.5, 2.0)


# ---------------------------------------------------------------------------- the findings


def thickening(t: Table) -> Outcome:
    """η_r at the highest stress above η_r at the lowest, for every α at φ = 0.5."""
    checks, measured = Checks(), []
    for a in t.alphas():
        curve = t.curve(a, PHI_REF, "eta_r")
        if len(curve) < 2:
            continue
        (lo_tau, lo), (hi_tau, hi) = curve[0], curve[-1]
        low = min(curve, key=lambda p: p[1].value)
        measured.append(f"{_a(a)}: η_r {lo} (τ/σ_r = {lo_tau:g}) → {hi} ({hi_tau:g})"
                        + (f", minimum {low[1]} at {low[0]:g}" if low[0] not in (lo_tau, hi_tau) else ""))
        checks.compare(f"{_a(a)} thickening", z_score(hi, lo))
        if lo_tau > TAU_LOW or hi_tau < TAU_HIGH:
            checks.missing.append(f"{_a(a)} at τ/σ_r = "
                                  + " and ".join(f"{x:g}" for x in (TAU_LOW, TAU_HIGH)
                                                 if x not in (lo_tau, hi_tau)))
    seen = [a for a in t.alphas() if len(t.curve(a, PHI_REF, "eta_r")) >= 2]
    if 1.0 not in seen:
        checks.missing.append("spheres")
    if not any(a > 1.0 for a in seen):
        checks.missing.append("dimers")
    return _outcome(measured, checks, f"needs two stresses at φ = {PHI_REF}")


def discontinuous(t: Table) -> Outcome:
    """S-shaped (γ̇ falls as τ rises, or the flow jams) above φ_c(α): ≈ 0.58 for α ≤ 1.5, between
    0.50 and 0.54 for α = 2; continuous below."""
    checks, measured = Checks(), []
    for a in (a for a in t.alphas() if a > 1.0):  # the statement is about dimers
        for phi in t.phis(a):
            taus = sorted({k[2] for k in t.points if k[0] == a and k[1] == phi})
            if len(taus) < 2:
                continue
            expect_dst = phi >= 0.58 - 1e-9 or (a >= 2.0 and phi >= 0.54 - 1e-9)
            jams = [tau for tau in taus if t.is_jammed(a, phi, tau)]
            rates = t.curve(a, phi, "shear_rate")
            zs = [z_score(r1, r0) for (_, r0), (_, r1) in zip(rates, rates[1:])]
            falls = [z for z in zs if z <= -SIGNIFICANCE]
            label = f"{_a(a)}, φ = {phi:g}"
            if jams or falls:
                how = (f"jammed at τ/σ_r = {', '.join(f'{x:g}' for x in jams)}" if jams
                       else "γ̇ falls as τ rises")
                measured.append(f"{label}: discontinuous ({how})")
                checks.record(label, expect_dst, "discontinuous, the paper has it continuous")
            elif zs and all(z >= SIGNIFICANCE for z in zs):
                measured.append(f"{label}: continuous (γ̇ rises at every step of τ)")
                checks.record(label, not expect_dst,
                              "continuous on this τ grid, the paper has it discontinuous")
            else:
                checks.undecided.append(f"{label}: γ̇ steps within {SIGNIFICANCE:g}σ")
    return _outcome(measured, checks, "needs stress sweeps at fixed φ")


def viscosity_alpha(t: Table) -> Outcome:
    """At fixed φ and τ, η_r falls from α = 1 to 1.5 (so spheres, α = 1.1 and 1.2 all lie above
    α = 1.5) and rises from 1.5 to 2: checked at every (φ, τ) where α = 1.5 and another α ran
    (the paper states it for every φ; φ = 0.5 is where its comparisons are drawn)."""
    checks, measured = Checks(), []
    states = sorted({(k[1], k[2]) for k in t.points}, key=lambda s: (s[0] != PHI_REF, s))
    for phi, tau in states:
        eta = {a: t.get(a, phi, tau, "eta_r") for a in (1.0, 1.1, 1.2, 1.5, 2.0)}
        if eta[1.5] is None or all(eta[a] is None for a in (1.0, 1.1, 1.2, 2.0)):
            continue
        where = f"τ/σ_r = {tau:g}" if phi == PHI_REF else f"φ = {phi:g}, τ/σ_r = {tau:g}"
        measured.append(f"{where}: " + ", ".join(f"{_a(a)} {e}" for a, e in eta.items() if e is not None))
        for a in (1.0, 1.1, 1.2, 2.0):
            if eta[a] is not None:
                checks.compare(f"{where}: {_a(a)} above α = 1.5", z_score(eta[a], eta[1.5]))
        for a in (1.0, 2.0):
            if eta[a] is None and phi == PHI_REF:
                checks.missing.append(f"{_a(a)} at τ/σ_r = {tau:g}")
    return _outcome(measured, checks, "needs α = 1.5 and another α at one φ and τ")


def jamming_fractions(t: Table, tau: float) -> dict:
    """α -> (φ_J, its error) from η_r(φ) at one stress, η_r ∝ (φ_J − φ)^-2 (PHYSICS.md §12)."""
    out = {}
    for a in t.alphas():
        pts = [(phi, t.get(a, phi, tau, "eta_r")) for phi in t.phis(a)]
        pts = [(phi, e) for phi, e in pts if e is not None]
        if len(pts) < 3:
            continue
        phi = [p for p, _ in pts]
        eta = [e.value for _, e in pts]
        err = [e.err for _, e in pts]
        try:
            ok = all(math.isfinite(x) and x > 0 for x in err)
            fit = fit_jamming(phi, eta, err if ok else None)
        except ValueError:
            continue
        out[a] = Estimate(fit.phi_J, fit.phi_J_err)
    return out


def phi_j0(t: Table) -> Outcome:
    """φ_J^0 rises from α = 1 to ≈ 1.2, a broad maximum to ≈ 1.5, then falls (to α = 2)."""
    fits = jamming_fractions(t, TAU_LOW)
    checks = Checks()
    measured = [f"{_a(a)}: φ_J^0 = {e}" for a, e in sorted(fits.items())]
    if 1.0 in fits and 1.2 in fits:
        checks.compare("φ_J^0(1.2) > φ_J^0(spheres)", z_score(fits[1.2], fits[1.0]))
    if 1.5 in fits and 2.0 in fits:
        checks.compare("φ_J^0(2) < φ_J^0(1.5)", z_score(fits[2.0], fits[1.5]), expect_positive=False)
    if 1.0 in fits and 1.5 in fits:  # the broad maximum: α = 1.5 above spheres too
        checks.compare("φ_J^0(1.5) > φ_J^0(spheres)", z_score(fits[1.5], fits[1.0]))
    checks.missing += [f"φ_J^0 of {_a(a)} (three φ at τ/σ_r = {TAU_LOW:g})"
                       for a in (1.0, 1.2, 1.5, 2.0) if a not in fits]
    return _outcome(measured, checks, f"needs three φ per α at τ/σ_r = {TAU_LOW:g}")


def phi_j1(t: Table) -> Outcome:
    """The maximum of φ_J^1(α) is much weaker than that of φ_J^0; φ_J^0 − φ_J^1 is largest at
    α = 1.5–2."""
    f0, f1 = jamming_fractions(t, TAU_LOW), jamming_fractions(t, TAU_HIGH)
    checks = Checks()
    measured = [f"{_a(a)}: φ_J^1 = {e}" for a, e in sorted(f1.items())]
    both = sorted(set(f0) & set(f1))
    if 1.0 in both and len(both) >= 3:
        rise0 = max(f0[a].value for a in both) - f0[1.0].value
        rise1 = max(f1[a].value for a in both) - f1[1.0].value
        err = math.hypot(max(e.err for e in f0.values()), max(e.err for e in f1.values()))
        measured.append(f"rise above spheres: φ_J^0 {rise0:.3f}, φ_J^1 {rise1:.3f}")
        checks.compare("weaker maximum of φ_J^1", z_score(Estimate(rise0, err), Estimate(rise1, 0)))
        contrast = {a: Estimate(f0[a].value - f1[a].value, math.hypot(f0[a].err, f1[a].err))
                    for a in both}
        measured.append("φ_J^0 − φ_J^1: " + ", ".join(f"{_a(a)} {c}" for a, c in contrast.items()))
        top = [c for a, c in contrast.items() if a >= 1.5]
        rest = [(a, c) for a, c in contrast.items() if a < 1.5]
        if top and rest:
            best = max(top, key=lambda c: c.value)
            for a, c in rest:
                checks.compare(f"contrast at α ≥ 1.5 above {_a(a)}", z_score(best, c))
    return _outcome(measured, checks, f"needs three φ per α at τ/σ_r = {TAU_LOW:g} and {TAU_HIGH:g}")


# |N1/τ| below this counts as "small": the paper gives no number; chosen here five times the
# effect of the contact stiffness on N1/τ that it quotes (of order 0.01; its §3.2, citing
# seto_normal_2018).
N1_SMALL = 0.05


def first_normal_difference(t: Table) -> Outcome:
    """N1 negative or small at every stress for α = 1.1, 1.2, 1.5; positive for α = 2 in the
    thickened state (τ/σ_r = 100) at φ = 0.5."""
    checks, measured = Checks(), []
    for a in (1.1, 1.2, 1.5):
        curve = t.curve(a, PHI_REF, "N1_tau")
        if not curve:
            checks.missing.append(_a(a))
            continue
        measured.append(f"{_a(a)}: N1/τ " + ", ".join(f"{e} ({tau:g})" for tau, e in curve))
        for tau, e in curve:
            checks.compare(f"{_a(a)}, τ/σ_r = {tau:g}: N1/τ < {N1_SMALL:g}",
                           z_score(e, Estimate(N1_SMALL, 0.0)), expect_positive=False)
    e = t.get(2.0, PHI_REF, TAU_HIGH, "N1_tau")
    if e is not None:
        measured.append(f"α = 2, τ/σ_r = {TAU_HIGH:g}: N1/τ {e}")
        checks.compare("α = 2 thickened: N1 > 0", z_score(e, Estimate(0.0, 0.0)))
    else:
        checks.missing.append(f"α = 2 at τ/σ_r = {TAU_HIGH:g}")
    return _outcome(measured, checks, f"needs dimers at φ = {PHI_REF}")


def second_normal_difference(t: Table) -> Outcome:
    """N2 negative; N2/τ ≈ −0.2 at low stress and ≈ −0.4 in the thickened state at φ = 0.5."""
    checks, measured = Checks(), []
    for a in t.alphas():
        lo, hi = t.get(a, PHI_REF, TAU_LOW, "N2_tau"), t.get(a, PHI_REF, TAU_HIGH, "N2_tau")
        if lo is None and hi is None:
            continue
        measured.append(f"{_a(a)}: N2/τ " + ", ".join(
            f"{e} ({tau:g})" for tau, e in ((TAU_LOW, lo), (TAU_HIGH, hi)) if e is not None))
        for tau, e in ((TAU_LOW, lo), (TAU_HIGH, hi)):
            if e is not None:
                checks.compare(f"{_a(a)}, τ/σ_r = {tau:g}: N2 < 0", z_score(e, Estimate(0, 0)),
                               expect_positive=False)
        if lo is not None and hi is not None:
            checks.compare(f"{_a(a)}: N2/τ more negative when thickened", z_score(hi, lo),
                           expect_positive=False)
        else:
            checks.missing.append(f"{_a(a)} at τ/σ_r = {TAU_HIGH if hi is None else TAU_LOW:g}")
    return _outcome(measured, checks, f"needs τ/σ_r = {TAU_LOW:g} or {TAU_HIGH:g} at φ = {PHI_REF}")


def friction_nonmonotonic(t: Table) -> Outcome:
    """μ_M(τ) at fixed φ, α first rises, then falls to a plateau: an interior maximum."""
    checks, measured = Checks(), []
    for a in t.alphas():
        curve = t.curve(a, PHI_REF, "mu_M")
        if len(curve) < 3:
            continue
        measured.append(f"{_a(a)}: μ_M " + ", ".join(f"{e} ({tau:g})" for tau, e in curve))
        top_tau, top = max(curve[1:-1], key=lambda p: p[1].value)
        checks.compare(f"{_a(a)}: μ_M({top_tau:g}) above μ_M({curve[0][0]:g})",
                       z_score(top, curve[0][1]))
        checks.compare(f"{_a(a)}: μ_M({top_tau:g}) above μ_M({curve[-1][0]:g})",
                       z_score(top, curve[-1][1]))
    return _outcome(measured, checks, f"needs three stresses at φ = {PHI_REF}")


J_CLOSE = 0.1  # two points "at the same J" when their J differ by less than this fraction


def friction_not_of_J(t: Table) -> Outcome:
    """μ_M is not a function of J alone (at fixed volume, imposed stress): two points of one α
    at the same J with different μ_M (the paper's crescent)."""
    checks, measured = Checks(), []
    for a in t.alphas():
        pts = [(phi, tau, t.get(a, phi, tau, "J"), t.get(a, phi, tau, "mu_M"))
               for phi in t.phis(a) for tau in t.taus(a, phi)]
        pts = [p for p in pts if p[2] is not None and p[3] is not None]
        best = None
        for i, p in enumerate(pts):
            for q in pts[i + 1:]:
                if abs(p[2].value - q[2].value) > J_CLOSE * max(p[2].value, q[2].value):
                    continue
                z = abs(z_score(p[3], q[3]))
                if best is None or z > best[0]:
                    best = (z, p, q)
        if best is None:
            continue
        z, p, q = best
        measured.append(f"{_a(a)}: J {p[2]} vs {q[2]} gives μ_M {p[3]} (φ {p[0]:g}, τ {p[1]:g}) vs "
                        f"{q[3]} (φ {q[0]:g}, τ {q[1]:g})")
        checks.compare(f"{_a(a)}: μ_M differs at equal J", z)
    return _outcome(measured, checks, f"needs two points of one α with J within {J_CLOSE:.0%}")


def order_parameter(t: Table) -> Outcome:
    """λ1 grows with α; dimers are more ordered below than above thickening (α = 1.1, 1.2, 2),
    α = 1.5 being rather insensitive to it."""
    checks, measured = Checks(), []
    for a in DIMER_ALPHAS:
        lo, hi = t.get(a, PHI_REF, TAU_LOW, "lambda1"), t.get(a, PHI_REF, TAU_HIGH, "lambda1")
        if lo is None and hi is None:
            checks.missing.append(_a(a))
            continue
        measured.append(f"{_a(a)}: λ1 " + ", ".join(
            f"{e} ({tau:g})" for tau, e in ((TAU_LOW, lo), (TAU_HIGH, hi)) if e is not None))
        if lo is not None and hi is not None and a != 1.5:
            checks.compare(f"{_a(a)}: λ1 higher below thickening", z_score(lo, hi))
        elif a != 1.5:
            checks.missing.append(f"{_a(a)} at τ/σ_r = {TAU_HIGH if hi is None else TAU_LOW:g}")
    for tau in (TAU_LOW, TAU_HIGH):  # more order at larger α: the extreme α measured
        have = [a for a in DIMER_ALPHAS if t.get(a, PHI_REF, tau, "lambda1") is not None]
        if len(have) >= 2:
            lo_a, hi_a = have[0], have[-1]
            checks.compare(f"τ/σ_r = {tau:g}: λ1({hi_a:g}) > λ1({lo_a:g})",
                           z_score(t.get(hi_a, PHI_REF, tau, "lambda1"), t.get(lo_a, PHI_REF, tau, "lambda1")))
    return _outcome(measured, checks, f"needs dimers at τ/σ_r = {TAU_LOW:g} and {TAU_HIGH:g}")


VORTICITY_LIMIT = math.pi / 4  # φ (angle of the director to vorticity) below this: vorticity-aligned


def director(t: Table) -> Outcome:
    """The director is along vorticity (φ ≈ 0) at low stress for α ≤ 1.5 and in the shear plane
    (φ ≈ π/2) at small positive θ at high stress for α ≥ 1.5; α > 1.7 never vorticity-aligned.
    "For α < 1.4 I never get alignment along the flow direction" is said of the unthickened state
    (its Fig. 10, τ/σ_r = 0.2), so α < 1.4 at high stress is shown but not scored: the paper's
    high-stress statement is for the larger aspect ratios."""
    checks, measured = Checks(), []
    limit = Estimate(VORTICITY_LIMIT, 0.0)
    for a in DIMER_ALPHAS:
        curve = t.curve(a, PHI_REF, "varphi")
        if not curve:
            checks.missing.append(_a(a))
            continue
        text = ", ".join(f"{e} ({tau:g})" for tau, e in curve)
        theta = t.get(a, PHI_REF, TAU_HIGH, "theta_axial")
        measured.append(f"{_a(a)}: φ_dir " + text
                        + (f"; θ at {TAU_HIGH:g}: {theta}" if theta is not None else ""))
        for tau, e in curve:
            if a <= 1.5 and tau == TAU_LOW:
                checks.compare(f"{_a(a)}, τ/σ_r = {tau:g}: vorticity-aligned", z_score(e, limit),
                               expect_positive=False)
            elif a > 1.7 or (tau == TAU_HIGH and a >= 1.4):
                checks.compare(f"{_a(a)}, τ/σ_r = {tau:g}: in the shear plane", z_score(e, limit))
        for tau in (TAU_LOW, TAU_HIGH):
            if a >= 1.5 and tau not in [x for x, _ in curve]:
                checks.missing.append(f"{_a(a)} at τ/σ_r = {tau:g}")
        if theta is not None and a >= 1.5:
            checks.compare(f"{_a(a)}: θ > 0 at τ/σ_r = {TAU_HIGH:g}", z_score(theta, Estimate(0, 0)))
    return _outcome(measured, checks, f"needs dimers at φ = {PHI_REF}")


ASPECT_TOLERANCE = 0.03


def dimer_rigidity(t: Table) -> Outcome:
    """Spring dimers keep their aspect ratio within 3 % at τ/σ_r = 100 (φ = 0.5, α = 1.5)."""
    checks, measured = Checks(), []
    for (a, phi, tau), point in sorted(t.points.items()):
        if tau != TAU_HIGH:
            continue
        worst = point.largest("aspect_deviation_max")
        if worst is None:
            continue
        measured.append(f"{_a(a)}, φ = {phi:g}: max |α_meas/α − 1| = {worst:.4f}")
        checks.record(f"{_a(a)}, φ = {phi:g}", worst <= ASPECT_TOLERANCE, f"deforms by {worst:.1%}")
    return _outcome(measured, checks, f"needs dimers at τ/σ_r = {TAU_HIGH:g}")


def onset_friction(t: Table) -> Outcome:
    """μ_M,c^1 (μ_M = μ_c + c J^1/2 fitted over φ at high stress) rises from 0.45 at α = 1.1 to
    0.62 at α = 2."""
    checks, measured, fits = Checks(), [], {}
    for a in DIMER_ALPHAS:
        pts = [(t.get(a, phi, TAU_HIGH, "J"), t.get(a, phi, TAU_HIGH, "mu_M")) for phi in t.phis(a)]
        pts = [(j, m) for j, m in pts if j is not None and m is not None]
        if len(pts) < 3:
            continue
        errs = [m.err for _, m in pts]
        try:
            fit = fit_mu_J([j.value for j, _ in pts], [m.value for _, m in pts],
                           errs if all(math.isfinite(e) and e > 0 for e in errs) else None)
        except ValueError:
            continue
        fits[a] = Estimate(fit.mu_c, fit.mu_c_err)
        measured.append(f"{_a(a)}: μ_M,c^1 = {fits[a]}")
    # "Rises from 1.1 to 2": the largest α fitted above the smallest, whichever have run; the
    # ends of the paper's range that have not are listed as missing.
    if len(fits) >= 2:
        lo, hi = min(fits), max(fits)
        checks.compare(f"μ_M,c^1({hi:g}) > μ_M,c^1({lo:g})", z_score(fits[hi], fits[lo]))
        checks.missing += [f"μ_M,c^1 of {_a(a)} (three φ at τ/σ_r = {TAU_HIGH:g})"
                           for a in (min(DIMER_ALPHAS), 2.0) if a not in fits]
    return _outcome(measured, checks, f"needs three φ per α at τ/σ_r = {TAU_HIGH:g}")


@dataclass(frozen=True)
class Finding:
    name: str
    section: str
    claim: str
    evaluate: Callable[[Table], Outcome]


FINDINGS = (
    Finding("thickening", "§3.1, Fig. 1", "flow curves shear-thin, then thicken between a "
            "frictionless state (τ ≪ σ_r) and a frictional one (τ ≫ σ_r), for spheres and dimers",
            thickening),
    Finding("discontinuous", "§3.1, Fig. 1", "thickening is discontinuous (S-shaped) above φ_c(α): "
            "φ_c ≈ 0.58 for α = 1.1–1.5, between 0.50 and 0.54 for α = 2", discontinuous),
    Finding("viscosity_alpha", "§3.1", "at given φ and τ, η_r falls from α = 1 to 1.5 (so α = 1, "
            "1.1, 1.2 lie above 1.5) and rises from 1.5 to 2", viscosity_alpha),
    Finding("phi_J0", "§3.1, Fig. 2", "φ_J^0 rises from α = 1 to ≈ 1.2, has a broad maximum to "
            "≈ 1.5, then falls", phi_j0),
    Finding("phi_J1", "§3.1, Fig. 2", "φ_J^1 has a much weaker maximum; φ_J^0 − φ_J^1 is largest "
            "at α = 1.5–2", phi_j1),
    Finding("N1", "§3.2, Figs. 3–4", "N1 negative or small at all stresses for α = 1.1, 1.2, 1.5; "
            "positive for α = 2 thickened at φ = 0.5", first_normal_difference),
    Finding("N2", "§3.2, Figs. 4–5", "N2 negative; N2/τ from ≈ −0.2 to ≈ −0.4 across thickening "
            "(checked: the sign and the direction; the values are shown)",
            second_normal_difference),
    Finding("mu_tau", "§3.3, Fig. 6", "μ_M first rises with τ, then falls to a plateau "
            "(non-monotonic)", friction_nonmonotonic),
    Finding("mu_J", "§3.3, Fig. 7", "μ_M is not a function of J alone (a crescent)",
            friction_not_of_J),
    Finding("mu_c1", "§3.3, Fig. 7", "μ_M,c^1 rises from 0.45 (α = 1.1) to 0.62 (α = 2)",
            onset_friction),
    Finding("lambda1", "§3.4, Fig. 8", "λ1 grows with α; more order below than above thickening, "
            "except α = 1.5 (insensitive)", order_parameter),
    Finding("director", "§3.4, Figs. 9–10", "director along vorticity at low stress for α ≤ 1.5, "
            "in the shear plane at small θ > 0 at high stress; α = 2 never vorticity-aligned",
            director),
    Finding("rigidity", "§2.6", "spring dimers keep their aspect ratio within 3 % at τ/σ_r = 100",
            dimer_rigidity),
)


def evaluate(rows, friction: float = PAPER_FRICTION, bond: str = PAPER_BOND) -> list:
    """[(Finding, Outcome)] for every finding, from summary rows (dicts of strings)."""
    return evaluate_table(Table(rows, friction, bond))


def evaluate_table(table: Table) -> list:
    """Each finding's outcome; one that read points whose only error bars are unconverged
    single-run ones says so: its verdict is provisional (seeds or longer runs settle it)."""
    results = []
    for finding in FINDINGS:
        table.unsettled = set()
        outcome = finding.evaluate(table)
        if table.unsettled and outcome.verdict in (REPRODUCED, NOT_REPRODUCED, PARTLY):
            outcome.verdict += " (provisional)"
            outcome.reason += (f"; provisional: {len(table.unsettled)} point(s) from one run whose "
                               "error bar has not converged (it may be too small)")
        results.append((finding, outcome))
    return results


def markdown(results) -> str:
    """The findings as one Markdown table."""
    lines = ["| finding | the paper says | densus measured | verdict | why |",
             "|---|---|---|---|---|"]
    for finding, outcome in results:
        cells = [f"{finding.name} ({finding.section})", finding.claim, outcome.measured,
                 f"**{outcome.verdict}**", outcome.reason]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"
