"""The truncated power law of floe areas: sampling, mean and maximum-likelihood fit.

Floe areas A (m^2) have the number density n(A) = k A^-alpha on [a_min, a_max]
(docs/seeding.md §1): alpha is the exponent of the probability density of
*area*, as in the sea-ice floe size distribution (FSD) literature's "pdf" form.
The cumulative form N(>A) ~ A^-(alpha - 1) has exponent alpha - 1, and the density
of the floe size D = sqrt(A) has exponent 2 alpha - 1.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["SeedingError", "fit_power_law", "power_law_mean", "power_law_sample"]


class SeedingError(ValueError):
    """Bad parameters of a generated floe field, or a target it cannot reach
    (pdem.fsd, pdem.laguerre, pdem.seeding); names the parameter and its value."""


def check_law(exponent: float, a_min: float, a_max: float) -> tuple[float, float, float]:
    """(alpha, a_min, a_max) as floats, or a SeedingError naming the bad one."""
    alpha, lo, hi = float(exponent), float(a_min), float(a_max)
    if not (math.isfinite(alpha) and alpha > 0):
        raise SeedingError(f"exponent = {exponent!r}: must be positive and finite")
    if not (math.isfinite(lo) and lo > 0):
        raise SeedingError(f"min_area = {a_min!r}: must be positive and finite (m^2)")
    if not (math.isfinite(hi) and hi > lo):
        raise SeedingError(f"max_area = {a_max!r}: must be finite and above min_area = {lo:g} m^2")
    return alpha, lo, hi


def inverse_cdf(u: np.ndarray, alpha: float, lo: float, hi: float) -> np.ndarray:
    """Areas (m^2) at the cumulative probabilities u in [0, 1) (docs/seeding.md eq. 2).

    With t = log(A/lo)/L, L = log(hi/lo), the law is the density ~ exp(x t) on
    [0, 1], x = (1 - alpha) L, so t = log1p(u expm1(x)) / x (t = u when x = 0).
    """
    big_l = math.log(hi / lo)
    x = (1.0 - alpha) * big_l
    t = u if abs(x) < 1e-12 else np.log1p(u * math.expm1(x)) / x
    return np.clip(lo * np.exp(big_l * t), lo, hi)


def power_law_sample(rng: np.random.Generator, n: int, exponent: float, a_min: float,
                     a_max: float) -> np.ndarray:
    """n areas (m^2) drawn from the law, by the inverse of its cumulative law."""
    alpha, lo, hi = check_law(exponent, a_min, a_max)
    return inverse_cdf(rng.random(int(n)), alpha, lo, hi)


def power_law_mean(exponent: float, a_min: float, a_max: float) -> float:
    """Mean area (m^2) of the law: the ratio of the integrals of A^(1 - alpha) and
    A^-alpha over [a_min, a_max]."""
    alpha, lo, hi = check_law(exponent, a_min, a_max)

    def moment(k: float) -> float:
        e = k + 1.0 - alpha
        return math.log(hi / lo) if abs(e) < 1e-12 else (hi ** e - lo ** e) / e

    return moment(1.0) / moment(0.0)


def _mean_t(x: float) -> float:
    """E[t] for the density ~ exp(x t) on [0, 1]: 1/(1 - e^-x) - 1/x."""
    if abs(x) < 1e-6:
        return 0.5 + x / 12.0
    return -1.0 / math.expm1(-x) - 1.0 / x


def fit_power_law(areas: Any, a_min: float, a_max: float) -> float:
    """Maximum-likelihood exponent alpha of n(A) ~ A^-alpha on [a_min, a_max].

    The law is conditional on the range, as in Clauset, Shalizi and Newman (2009)
    with an upper truncation added: areas outside [a_min, a_max] are left out. The
    log-likelihood (docs/seeding.md eq. 3) is concave in alpha; its score equation
    mean(log A) = E_alpha[log A] has one root (E decreases with alpha), found by
    bisection to 1e-13. Needs two or more areas in range, not all at one end.
    """
    lo, hi = float(a_min), float(a_max)
    check_law(1.0, lo, hi)
    a = np.asarray(areas, dtype=np.float64).ravel()
    a = a[np.isfinite(a) & (a >= lo) & (a <= hi)]
    if a.size < 2:
        raise SeedingError(f"fit_power_law: {a.size} area(s) in [{lo:g}, {hi:g}] m^2; "
                           f"needs at least 2")
    big_l = math.log(hi / lo)
    target = float(np.mean(np.log(a / lo))) / big_l
    if not 0.0 < target < 1.0:
        raise SeedingError("fit_power_law: every area is at one end of the range")
    # x = (1 - alpha) L; E[t](x) increases from 0 (x -> -inf) to 1 (x -> +inf)
    x_lo, x_hi = -1.0, 1.0
    while _mean_t(x_lo) > target:
        x_lo *= 2.0
    while _mean_t(x_hi) < target:
        x_hi *= 2.0
    for _ in range(300):
        mid = 0.5 * (x_lo + x_hi)
        if _mean_t(mid) < target:
            x_lo = mid
        else:
            x_hi = mid
        if x_hi - x_lo < 1e-13 * max(1.0, abs(mid)):
            break
    return 1.0 - 0.5 * (x_lo + x_hi) / big_l
