"""Field contact and bond stiffness from an allowed overlap (issue 15 part 6).

The contact law of the paper is set for its 1 m/s two-floe collision, which holds the
field runs to steps of 0.1-0.25 s. Floe-scale sea-ice models step at seconds
(SubZero 10 s; Subzero.jl 20 s with a softened modulus; Granular.jl about 4 s). This
module sets the stiffness from what a field run needs instead: a head-on pair of
typical floes closing at the field's design speed U must stop within an overlap of a
fraction f of the floe size D. The rule is on when ``contact.allowed_overlap`` = f is
set (with ``contact.design_speed`` = U); unset, nothing changes (``resolve`` returns
the configuration it is given). Derivation and measurements: docs/model.md §5,
"Field steps of seconds".

The typical pair (the geometry the rule assumes): two equal square floes of side D,
thickness h and density rho_i (mass M = rho_i h D^2 each), closing face to face along
the line of their centres without turning, so m_eff = M/2; their contact is the whole
face, of length L = D and area S = h D, and an overlap of width delta has the volume
V = S delta. Energy balance with the energy function omega(V) = k_ne l^(4-3m) V^m of
pdem.kernels.forces (l = contact.energy_length, or h):

    1/2 m_eff U^2 = k_ne l^(4-3m) V_max^m,   V_max = h D (f D)
    =>  k_ne = rho_i h D^2 U^2 / (4 l^(4-3m) (f h D^2)^m)                 (N/m^3)

At the deepest point the normal stiffness along the overlap is
k_n = d^2 omega/d delta^2 = m (m - 1) omega(V_max)/(f D)^2, so omega_0^2 = k_n/m_eff =
m (m - 1)/2 (U/(f D))^2, whatever the floe mass: the critical step 2/omega_0 =
2 f D/(sqrt(m (m - 1)/2) U).

With ``contact.elastic = "linear"`` (eq 15's spring F_e = k_ne V, so
omega(V) = k_ne V^2/(2 S)) the same balance gives k_ne = rho_i U^2/(2 f^2 D), and the
stiffness and the step are those of the energy law with m = 2 (k_n = k_ne h D,
2/omega_0 = 2 f D/U). The ``youngs`` reading takes its stiffness from E and is not
offered the rule (a config error).

The tangential (Mindlin) spring k_t = k_s L delta^(kappa-1) is set to Mindlin's ratio
k_t/k_n = 2 (1 - nu)/(2 - nu) of the normal one at that overlap, so that it does not
hold the step (left at its default k_s it would be 3e5 times the soft normal spring of
the reanalysis case).

The bonds are softened by the same principle: a bonded pair of typical floes (face
length D, centroid-to-face distances summing to D, so the bond's spring is E_n h)
pulled apart at U stops within f D: 1/2 m_eff U^2 = 1/2 E_n h (f D)^2, i.e.
E_n = rho_i U^2/(2 f^2) with E_n = E (1 - nu)/((1 + nu)(1 - 2 nu)) of eq (17), a bond
strain of f at the design load, whatever D and h. The bond strengths stay stresses,
so the fracture thresholds are the same forces.

The ridging pressure k_r h, the hardening k_np and the dashpot eta are left as they
are: they are strengths and dissipation, not stiffness.
"""

import math
from dataclasses import dataclass, replace

from pdem.config import Config

__all__ = ["SoftStiffness", "bond_modulus", "contact_stiffness", "critical_step", "derive",
           "describe", "floe_size", "linear_contact_stiffness", "mindlin_ratio", "resolve",
           "tangential_stiffness"]


@dataclass(frozen=True)
class SoftStiffness:
    """What the rule derives for a configuration (SI units)."""

    design_speed: float  #: U, closing speed of the typical pair (m/s)
    floe_size: float  #: D, typical floe size (m)
    overlap: float  #: f D, allowed overlap width (m)
    k_ne: float  #: contact stiffness (N/m^3)
    k_s: float  #: tangential stiffness (N/m^kappa)
    youngs_modulus: float  #: bond Young's modulus E (Pa)
    dt_contact: float  #: critical step 2/omega_0 of the typical contact at f D (s)
    dt_bond: float  #: critical step of the typical bonded pair at strain f (s)
    dt_expected: float  #: min(dt_max, dt_safety x the smaller of the two) (s)


def floe_size(cfg: Config) -> float:
    """Typical floe size D (m): contact.design_floe_size, else from the domain: the side
    of the squares (two_squares), the square root of the mean area of a seeded field
    (a power law: pdem.fsd.power_law_mean; uniform: C Lx Ly / n_floes, land
    neglected), or the side of a Voronoi cell scaled by
    (1 - shrink), sqrt(Lx Ly / n_floes) (1 - shrink)."""
    c, d = cfg.contact, cfg.domain
    if c.design_floe_size is not None:
        return float(c.design_floe_size)
    if d.layout == "two_squares":
        return float(d.floe_size)
    if d.concentration is not None and d.size_law == "power_law":
        from pdem.fsd import power_law_mean

        return math.sqrt(power_law_mean(d.fsd_exponent, d.min_floe_area, d.max_floe_area))
    lx, ly = d.size
    if d.concentration is not None:  # uniform seeded: n_floes floes hold C of the basin
        return math.sqrt(d.concentration * lx * ly / d.n_floes)
    return math.sqrt(lx * ly / d.n_floes) * (1.0 - d.shrink)


def contact_stiffness(speed: float, size: float, thickness: float, rho_i: float,
                      fraction: float, energy_length: float | None, m: float) -> float:
    """k_ne (N/m^3) at which the typical pair (module docstring) closing at `speed`
    (m/s) stops at an overlap of `fraction` x `size` (m): the energy balance
    1/2 m_eff U^2 = k_ne l^(4-3m) V_max^m inverted, m_eff = rho_i h D^2/2 (kg),
    V_max = f h D^2 (m^3), l = energy_length (m; None: the thickness h)."""
    ell = thickness if energy_length is None else energy_length
    energy = 0.25 * rho_i * thickness * size * size * speed * speed  # J
    v_max = fraction * thickness * size * size  # m^3
    return energy / (ell ** (4.0 - 3.0 * m) * v_max ** m)


def linear_contact_stiffness(speed: float, size: float, rho_i: float,
                             fraction: float) -> float:
    """k_ne (N/m^3) of contact.elastic = linear (F_e = k_ne V) at which the typical pair
    closing at `speed` (m/s) stops at `fraction` x `size` (m): 1/2 m_eff U^2 =
    k_ne V_max^2/(2 S) with S = h D, V_max = f h D^2, i.e. rho_i U^2/(2 f^2 D)."""
    return rho_i * speed * speed / (2.0 * fraction * fraction * size)


def mindlin_ratio(poisson_ratio: float) -> float:
    """Mindlin's tangential-to-normal stiffness ratio 2 (1 - nu)/(2 - nu) (1)."""
    return 2.0 * (1.0 - poisson_ratio) / (2.0 - poisson_ratio)


def tangential_stiffness(speed: float, size: float, thickness: float, rho_i: float,
                         fraction: float, m: float, kappa: float,
                         poisson_ratio: float) -> float:
    """k_s (N/m^kappa) whose spring k_t = k_s D delta^(kappa-1) at delta = f D is
    mindlin_ratio(nu) times the normal stiffness m (m - 1) omega(V_max)/delta^2 (N/m)
    of the typical pair there."""
    delta = fraction * size
    energy = 0.25 * rho_i * thickness * size * size * speed * speed
    k_n = m * (m - 1.0) * energy / (delta * delta)
    return mindlin_ratio(poisson_ratio) * k_n / (size * delta ** (kappa - 1.0))


def bond_modulus(speed: float, rho_i: float, fraction: float, poisson_ratio: float) -> float:
    """Young's modulus E (Pa) whose eq-(17) modulus E_n = rho_i U^2/(2 f^2) stops a
    bonded typical pair parting at `speed` (m/s) at a bond strain `fraction`."""
    nu = poisson_ratio
    e_n = rho_i * speed * speed / (2.0 * fraction * fraction)
    return e_n * (1.0 + nu) * (1.0 - 2.0 * nu) / (1.0 - nu)


def critical_step(speed: float, size: float, fraction: float, m: float,
                  tangential_ratio: float = 0.0) -> float:
    """2/omega_0 (s) of the typical contact at its deepest point (module docstring):
    omega_0 = sqrt((1 + r) m (m - 1)/2) U/(f D), with r = k_t/k_n."""
    w0 = math.sqrt((1.0 + tangential_ratio) * m * (m - 1.0) / 2.0) * speed / (fraction * size)
    return 2.0 / w0


def derive(cfg: Config) -> SoftStiffness | None:
    """The rule's values for `cfg`, or None when contact.allowed_overlap is unset."""
    c, ice, t = cfg.contact, cfg.ice, cfg.time
    f = c.allowed_overlap
    if f is None:
        return None
    u, d, h, rho, nu = c.design_speed, floe_size(cfg), ice.thickness, ice.rho_i, \
        ice.poisson_ratio
    if c.elastic == "linear":  # omega = k_ne V^2/(2 S): the energy law's m = 2 stiffness
        m = 2.0
        k_ne = linear_contact_stiffness(u, d, rho, f)
    else:
        m = c.m
        k_ne = contact_stiffness(u, d, h, rho, f, c.energy_length, m)
    k_s = tangential_stiffness(u, d, h, rho, f, m, c.mindlin_kappa, nu)
    dt_contact = critical_step(u, d, f, m, mindlin_ratio(nu))  # k_n + k_t, as forces.py
    # bonded typical pair: omega_b = sqrt(E_n h / m_eff) = U/(f D)
    dt_bond = 2.0 * f * d / u
    dt_crit = min(dt_contact, dt_bond) if cfg.bond.enabled else dt_contact
    dt_expected = t.dt if t.dt is not None else min(t.dt_max, t.dt_safety * dt_crit)
    return SoftStiffness(design_speed=u, floe_size=d, overlap=f * d, k_ne=k_ne, k_s=k_s,
                         youngs_modulus=bond_modulus(u, rho, f, nu), dt_contact=dt_contact,
                         dt_bond=dt_bond, dt_expected=dt_expected)


def resolve(cfg: Config) -> Config:
    """The configuration the mechanics use: with contact.allowed_overlap set, k_ne,
    k_s and ice.youngs_modulus replaced by the rule's values (derive); unset, `cfg`
    itself. The rule reads none of the values it replaces, so resolving twice gives
    the same configuration."""
    s = derive(cfg)
    if s is None:
        return cfg
    return replace(cfg, contact=replace(cfg.contact, k_ne=s.k_ne, k_s=s.k_s),
                   ice=replace(cfg.ice, youngs_modulus=s.youngs_modulus))


def describe(cfg: Config) -> str | None:
    """One line on what the rule sets (the drivers print it at start, the output keeps
    it as its ``stiffness`` attribute), or None when it is off."""
    s = derive(cfg)
    if s is None:
        return None
    c = cfg.contact
    bond = (f", bond E = {s.youngs_modulus:.4g} Pa (dt_crit {s.dt_bond:.3g} s)"
            if cfg.bond.enabled else f", bond E = {s.youngs_modulus:.4g} Pa (no bonds)")
    return (f"contact.allowed_overlap = {c.allowed_overlap:g} of D = {s.floe_size:.4g} m "
            f"({s.overlap:.3g} m) at {s.design_speed:g} m/s: k_ne = {s.k_ne:.4g} N/m^3, "
            f"k_s = {s.k_s:.4g} N/m^{c.mindlin_kappa:g} (contact dt_crit {s.dt_contact:.3g} s)"
            f"{bond}; expected step {s.dt_expected:.3g} s")
