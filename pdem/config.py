"""Every parameter of pdem in one tree of frozen dataclasses; TOML in, TOML out.

Each field carries metadata: ``doc`` (short meaning), ``units`` (SI; ``"1"`` for a
dimensionless number, ``"-"`` for a flag, name or list of names) and its allowed range
(``lo``/``hi``/``lo_open``/``hi_open``/``choices``), which drive validation, error
messages and ``docs/config.md``. An unset (None) value is written to TOML by leaving
its key out, so every optional field has the default None and round trips exactly.
"""

import difflib
import math
import tomllib
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

__all__ = [
    "PRESETS", "Bond", "Config", "ConfigError", "Contact", "Domain", "Drag", "Flow", "Geo",
    "Grains", "Ice",
    "Land", "Output", "Parallel", "Time", "apply_overrides", "describe_range", "dump", "from_dict",
    "load", "loads",
    "preset", "reference", "save", "to_dict", "validate",
]


class ConfigError(ValueError):
    """A bad configuration value; ``key``, ``value`` and ``source`` say which and where."""

    def __init__(self, message, *, key=None, value=None, source=None):
        super().__init__(message)
        self.key, self.value, self.source = key, value, source


def _f(default, units, doc, lo=None, hi=None, *, lo_open=False, hi_open=False, choices=None,
       zero_is_none=False, empty_ok=False):
    md = dict(doc=doc, units=units, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open,
              choices=choices, zero_is_none=zero_is_none, empty_ok=empty_ok)
    return field(default=default, metadata=md)


def _pos(default, units, doc, **kw):
    return _f(default, units, doc, 0.0, lo_open=True, **kw)


def _nonneg(default, units, doc):
    return _f(default, units, doc, 0.0)


@dataclass(frozen=True)
class Ice:
    """Material of the floes (paper Table 1)."""

    rho_i: float = _pos(920.0, "kg/m^3", "ice density")
    thickness: float = _pos(1.0, "m", "floe thickness h")
    youngs_modulus: float = _pos(1e9, "Pa", "Young's modulus E")
    poisson_ratio: float = _f(0.3, "1", "Poisson ratio nu", -1.0, 0.5, lo_open=True, hi_open=True)
    thickness_law: str = _f("constant", "-", "floe thickness: constant (ice.thickness), "
                            "lognormal (mean ice.thickness, standard deviation "
                            "thickness_std, seeded by domain.seed) or file (thickness_file "
                            "at the floe centroids); docs/seeding.md",
                            choices=("constant", "lognormal", "file"))
    thickness_std: float = _nonneg(0.0, "m", "lognormal: standard deviation of the thickness")
    thickness_file: str = _f("", "-", "file: netCDF file of a gridded thickness field (placed "
                             "by [geo])", empty_ok=True)
    thickness_variable: str = _f("", "-", "file: its variable; empty: standard_name "
                                 "sea_ice_thickness or a common name", empty_ok=True)


@dataclass(frozen=True)
class Contact:
    """Normal (viscoelastic / ridging) and tangential contact law, eqs. (5)-(16)."""

    k_ne: float = _pos(1e7, "N/m^3", "elastic stiffness")
    k_np: float = _nonneg(5e5, "N/m^3", "plastic stiffness")
    k_r: float = _nonneg(8e6, "N/m^3", "ridge strength")
    eta: float = _nonneg(5e6, "N s/m^3", "damping coefficient")
    m: float = _f(3.0, "1", "energy exponent, omega = k_ne V_c^m", 1.0)
    mu: float = _nonneg(0.1, "1", "Coulomb friction coefficient")
    mindlin_kappa: float = _f(1.5, "1", "Mindlin exponent kappa", 1.0)
    k_s: float = _nonneg(1e7, "N/m^kappa", "tangential (Mindlin) stiffness")
    ridging: bool = _f(True, "-", "use the plastic ridging branch (15)")
    yield_dashpot: str = _f("implicit", "-", "the dashpot in the yield test and the ridged "
                            "volume: implicit (backward Euler, the bits of pdem <= 0.1; the "
                            "ridged volume depends on dt) or midpoint (trapezoidal: converges "
                            "in dt; docs/model.md §5)", choices=("implicit", "midpoint"))
    ridged_ice: str = _f("overlap", "-", "where ridged ice goes: overlap (it stays a "
                         "permanent overlap of the two floes, counted in both; the bits of "
                         "pdem <= 0.1) or thickness (each step it moves into the thickness "
                         "of the floes, whose footprints shrink: ice volume and mass "
                         "conserved; docs/model.md §2)", choices=("overlap", "thickness"))
    verlet_skin: float = _nonneg(0.05, "1", "broad-phase skin as a fraction of the largest "
                                 "bounding radius: candidate pairs are reused until a floe "
                                 "moves half of it (0: a fresh cell list every step); any "
                                 "value gives the same results")
    motion_bound: bool = _f(True, "-", "skip the narrow phase of a listed pair while a bound "
                            "on how far its floes moved since it was found apart says it "
                            "still is (speed only: the same results either way; off with "
                            "ridged_ice = thickness and periodic domains; docs/contact.md)")
    energy_length: float | None = _pos(None, "m", "length l in omega = k_ne l^(4-3m) V^m; "
                                       "unset or 0 = contact thickness h", zero_is_none=True)
    elastic: str = _f("linear", "-", "the elastic force of both branches: linear (eq 15's "
                      "spring k_ne V; §3.1's damped pulse), energy (F_e = omega'(V) S, omega "
                      "= k_ne l^(4-3m) V^m, the law of pdem <= 0.1 and of the field presets) "
                      "or youngs ((M/L) V, M the plane-strain modulus of ice.youngs_modulus "
                      "and ice.poisson_ratio, L the pair's length; docs/model.md §2)",
                      choices=("linear", "energy", "youngs"))
    allowed_overlap: float | None = _f(None, "1", "field stiffness rule (pdem.stiffness): "
                                       "the overlap a head-on pair of typical floes closing "
                                       "at design_speed stops within, as a fraction of the "
                                       "floe size; sets k_ne, k_s and the bond modulus "
                                       "(ice.youngs_modulus); unset or 0 = off",
                                       0.0, 0.5, lo_open=True, zero_is_none=True)
    design_speed: float | None = _pos(None, "m/s", "closing speed of the typical pair of "
                                      "the stiffness rule (needed with allowed_overlap)")
    design_floe_size: float | None = _pos(None, "m", "typical floe size D of the stiffness "
                                          "rule; unset = from the domain (two_squares: "
                                          "floe_size; voronoi: sqrt(Lx Ly / n_floes) "
                                          "(1 - shrink))")


@dataclass(frozen=True)
class Bond:
    """Freeze-fracture bonds between floes sharing a face, eqs. (17)-(19)."""

    enabled: bool = _f(False, "-", "freeze touching floes together at t = 0")
    sigma_n: float = _pos(50e3, "Pa", "normal bond strength")
    cohesion_ratio: float = _nonneg(2.0, "1", "cohesion C as a multiple of sigma_n")
    tan_theta: float = _nonneg(0.3, "1", "internal friction tan(theta)")
    stress_scale: float = _pos(1.0, "1", "factor on bond stresses before the failure test")
    shear_strength: str = _f("strength", "-", "sigma_s_bar = C - tan(theta) x (strength: "
                             "sigma_n_bar; stress: the corner's normal stress)",
                             choices=("strength", "stress"))
    damping_ratio: float = _nonneg(0.0, "1", "viscous damping of each bond end, fraction of "
                                   "critical")
    freeze_tolerance: float = _nonneg(1e-3, "m", "largest face gap bridged at freezing")
    weibull_modulus: float = _nonneg(0.0, "1", "bond strengths Weibull-distributed with this "
                                     "modulus, mean sigma_n (and C); 0: all equal")
    compressive_strength: float = _nonneg(0.0, "Pa", "a bond whose compressive stress (times "
                                          "stress_scale) reaches this crushes and fails; "
                                          "0: never (the paper)")


@dataclass(frozen=True)
class Drag:
    """Air and water drag (2)-(3) and Coriolis (4)."""

    enabled: bool = _f(True, "-", "apply air and water drag")
    c_a: float = _nonneg(0.001, "1", "air drag coefficient")
    c_w: float = _nonneg(0.005, "1", "water drag coefficient")
    rho_a: float = _pos(1.293, "kg/m^3", "air density")
    rho_w: float = _pos(1000.0, "kg/m^3", "sea water density")
    coriolis: bool = _f(False, "-", "apply the Coriolis force")
    latitude_deg: float = _f(75.0, "deg", "latitude for f = 2 Omega sin(lat)", -90.0, 90.0)
    omega_earth: float = _pos(7.2921e-5, "rad/s", "Earth's rotation rate Omega")


@dataclass(frozen=True)
class Flow:
    """A synthetic wind or current field."""

    kind: str = _f("uniform", "-", "field shape; file: gridded netCDF", choices=(
        "uniform", "shear", "file"))
    speed: float = _nonneg(0.0, "m/s", "speed (shear: at the top and bottom edges)")
    direction_deg: float = _f(0.0, "deg", "direction blown toward, counter-clockwise from +x")
    ramp_time: float = _nonneg(0.0, "s", "switch the field on linearly over this time (0: at once)")
    path: str = _f("", "-", "file: netCDF file or glob, concatenated along time", empty_ok=True)
    u_variable: str = _f("", "-", "file: eastward (or grid-x) component; empty: recognised",
                         empty_ok=True)
    v_variable: str = _f("", "-", "file: northward (or grid-y) component; empty: recognised",
                         empty_ok=True)
    grid_crs: str = _f("", "-", "file: CRS of a projected grid without grid_mapping", empty_ok=True)
    depth: float = _nonneg(0.0, "m", "file: the depth level nearest to this is used")
    missing: str = _f("error", "-", "file: missing values (NaN) under a floe", choices=(
        "error", "zero"))


@dataclass(frozen=True)
class Geo:
    """Where the basin lies on the Earth and when t = 0 is (for file forcing)."""

    crs: str = _f("auto", "-", "model-plane CRS; auto: EPSG:3413 north, EPSG:3976 south")
    origin_lonlat: tuple[float, float] = _f((0.0, 80.0), "deg", "(lon, lat) of the basin's "
                                            "lower-left corner (x = y = 0)", -360.0, 360.0)
    start_date: str = _f("2000-01-01T00:00:00", "-", "date and time (UTC) of t = 0, ISO 8601")


@dataclass(frozen=True)
class Domain:
    """Basin and initial floe field; the basin is [0, Lx] x [0, Ly]."""

    size: tuple[float, float] = _pos((100e3, 100e3), "m", "basin size (Lx, Ly)")
    layout: str = _f("voronoi", "-", "initial floe field; file: the polygons of floe_file",
                     choices=("voronoi", "two_squares", "file"))
    n_floes: int = _f(1000, "1", "number of floes", 1)
    mean_floe_area: float = _pos(10e6, "m^2", "nominal mean floe area")
    floe_size: float = _pos(20e3, "m", "side of each square (two_squares)")
    initial_speed: float = _nonneg(0.0, "m/s", "speed of each square toward the other")
    seed: int = _f(1, "1", "random seed of the floe field", 0)
    shrink: float = _f(0.0, "1", "each Voronoi floe scaled by (1 - shrink) about its centroid",
                       0.0, 1.0, hi_open=True)
    floe_file: str = _f("", "-", "file: GeoJSON, shapefile or GeoPackage of floe polygons "
                        "(docs/geo.md)", empty_ok=True)
    floe_crs: str = _f("", "-", "file: CRS of floe_file's coordinates; empty: the file's "
                       "(GeoJSON without one: lon/lat, RFC 7946); model: model-plane metres",
                       empty_ok=True)
    walls: tuple[str, ...] = _f(("left", "right", "bottom", "top"), "-", "fixed boundaries",
                               choices=("left", "right", "bottom", "top"))
    periodic: tuple[str, ...] = _f((), "-", "periodic axes: a floe leaving the basin across "
                                   "x = Lx comes back at x = 0 (and y), contacts and bonds "
                                   "act across the seam; no wall on a periodic side",
                                   choices=("x", "y"))
    wall_velocity_left: tuple[float, float] = _f((0.0, 0.0), "m/s", "velocity (u, v) of the "
                                                 "left wall (docs/model.md §4, Moving walls)")
    wall_velocity_right: tuple[float, float] = _f((0.0, 0.0), "m/s", "velocity (u, v) of "
                                                  "the right wall")
    wall_velocity_bottom: tuple[float, float] = _f((0.0, 0.0), "m/s", "velocity (u, v) of "
                                                   "the bottom wall")
    wall_velocity_top: tuple[float, float] = _f((0.0, 0.0), "m/s", "velocity (u, v) of the "
                                                "top wall")

    concentration: float | None = _f(None, "1", "voronoi: ice concentration (floe area / "
                                     "ocean area) of a field seeded in the ocean by "
                                     "pdem.seeding; unset = the plain Voronoi field",
                                     0.0, 1.0, lo_open=True, hi_open=True)
    size_law: str = _f("uniform", "-", "with concentration: floe areas of uniform sites "
                       "(n_floes cells) or a power law", choices=("uniform", "power_law"))
    fsd_exponent: float = _pos(1.75, "1", "power_law: alpha of n(A) ~ A^-alpha, the number "
                               "density of floe areas")
    min_floe_area: float | None = _pos(None, "m^2", "power_law: smallest floe area")
    max_floe_area: float | None = _pos(None, "m^2", "power_law: largest floe area")

    def wall_velocities(self) -> dict[str, tuple[float, float]]:
        """(u, v) (m/s) of every side with a moving wall."""
        out = {}
        for side in ("left", "right", "bottom", "top"):
            vel = tuple(float(c) for c in getattr(self, f"wall_velocity_{side}"))
            if vel != (0.0, 0.0):
                out[side] = vel
        return out


@dataclass(frozen=True)
class Land:
    """Coastlines and islands: immovable land polygons read from a file (docs/geo.md)."""

    path: str = _f("", "-", "GeoJSON, shapefile or GeoPackage of land polygons; empty: no "
                   "land", empty_ok=True)
    crs: str = _f("", "-", "CRS of the land file's coordinates; empty: the file's (GeoJSON "
                  "without one: lon/lat, RFC 7946); model: model-plane metres", empty_ok=True)
    max_piece_size: float = _pos(5000.0, "m", "largest bounding radius of a convex land piece "
                                 "(pdem.land)")
    initial_floes: str = _f("error", "-", "initial floes that overlap the land: error (stop "
                            "before the first step, naming the floe) or clip (cut the land out "
                            "of them, report it); seeded fields never overlap it",
                            choices=("error", "clip"))


@dataclass(frozen=True)
class Time:
    """Run length, time step and reporting intervals."""

    t_end: float = _pos(14000.0, "s", "simulated time")
    dt: float | None = _pos(None, "s", "fixed time step; unset or 0 = adaptive", zero_is_none=True)
    dt_safety: float = _f(0.2, "1", "fraction of the critical step", 0.0, 1.0, lo_open=True)
    dt_max: float = _pos(1.0, "s", "largest adaptive time step")
    output_interval: float = _pos(100.0, "s", "interval between progress log lines")
    diagnostics_interval: float = _pos(10.0, "s", "interval between diagnostics records")
    fault_move_fraction: float = _pos(0.1, "1", "stop when a floe moves more than this "
                                      "fraction of its bounding radius in one step")
    fault_overlap_fraction: float = _pos(0.5, "1", "stop when two floes overlap over more than "
                                         "this fraction of the smaller floe's area (a floe "
                                         "in a wall: of its own area)")
    integrator: str = _f("verlet", "-", "verlet: kick (dt(n-1) + dt(n))/2 and the approach "
                         "bound held through a contact, second order for a varying step, "
                         "elastic contacts conserve energy to 1e-4 at the default step; "
                         "leapfrog: kick dt(n) (the bits of pdem <= 0.1; the field presets "
                         "keep it) (docs/model.md §5)", choices=("leapfrog", "verlet"))
    allow_unstable_dt: bool = _f(False, "-", "run on (warned, counted in the diagnostics "
                                 "n_unstable_steps) when a fixed time.dt exceeds the "
                                 "stability bound of the contacts or bonds; false: stop")
    land_on_schedule: bool = _f(True, "-", "shorten the step that would pass a snapshot, "
                                "diagnostics or other time schedule so that it lands on it "
                                "(records exactly every interval); false: a record at the first "
                                "step at or after its time (the bits of pdem <= 0.1; the "
                                "presets keep it, config.PRESET_SCHEDULE)")


@dataclass(frozen=True)
class Parallel:
    """MPI decomposition and load balance."""

    dims: tuple[int, int] = _f((0, 0), "1", "ranks along x and y; 0 = MPI chooses", 0)
    rebalance_every: int = _f(100, "1", "steps between load-balance checks; 0 = never", 0)
    imbalance_threshold: float = _nonneg(0.1, "1", "max/mean floe count - 1 that triggers it")
    halo_skin: float = _nonneg(500.0, "m", "halo width beyond 2 R_max")
    debug: bool = _f(False, "-", "check floe ownership and counts after every step")
    field_parts: bool = _f(True, "-", "on several ranks each rank builds only its part of "
                           "a plain Voronoi field (no land, bonds or grains; the same bits)")
    memory_check: bool = _f(True, "-", "refuse a run whose estimated memory exceeds "
                            "parallel.memory_limit, before anything is allocated")
    memory_limit: float | None = _pos(None, "B", "memory a node may use; unset or 0 = what "
                                      "the node has available (MemAvailable, cgroup limit)",
                                      zero_is_none=True)


@dataclass(frozen=True)
class Output:
    """The HDF5 output file."""

    path: str = _f("output/pdem.h5", "-", "HDF5 output file")
    snapshot_interval: float = _pos(1000.0, "s", "interval between floe-state snapshots")
    checkpoint_interval: float | None = _pos(None, "s", "interval between checkpoints; unset: none")
    checkpoint_wall_interval: float | None = _pos(None, "s", "wall-clock time between "
                                                  "checkpoints; unset: none")
    checkpoint_keep: int = _f(3, "1", "checkpoints kept (older ones deleted); 0: all", 0)
    checkpoint_steps: int = _f(0, "1", "steps between checkpoints; 0: none", 0)
    lonlat: bool = _f(True, "-", "write where the model plane lies: the CF grid mapping "
                      "/snapshot/crs and the centroids' lon, lat at every snapshot")


#: Names of the gridded fields (pdem.gridding.FIELDS, in its order).
GRID_FIELDS = ("concentration", "thickness", "volume_per_area", "ice_volume", "u", "v",
               "divergence", "shear", "vorticity", "ridge_density", "lead_fraction")


@dataclass(frozen=True)
class Gridded:
    """Gridded (Eulerian) fields written while the model runs (docs/gridding.md)."""

    enabled: bool = _f(False, "-", "grid the owned floes of every rank every grid.interval "
                       "into a CF netCDF file while the run goes (after a run: pdem grid)")
    dx: float = _pos(10e3, "m", "cell size of the grid over the basin: round(L / dx) cells "
                     "of L / n along each axis (also pdem grid's default)")
    interval: float = _pos(3600.0, "s", "simulated time between gridded records")
    target: str = _f("", "-", "netCDF file of a target grid (1-D projected x/y and a CF "
                     "grid_mapping); empty: the basin at grid.dx", empty_ok=True)
    path: str = _f("", "-", "netCDF file of the run-time fields; empty: <output stem>"
                   "_grid.nc beside the output file", empty_ok=True)
    fields: tuple[str, ...] = _f((), "-", "fields to write; empty: all", choices=GRID_FIELDS)


# --- breakable floes (issue 19): [grains] ------------------------------------------


@dataclass(frozen=True)
class Grains:
    """Breakable floes: every floe a cluster of bonded convex grains (docs/lifecycle.md)."""

    enabled: bool = _f(False, "-", "build every floe as a Voronoi tessellation of convex "
                       "grains at grain_size, bonded along their shared faces with the "
                       "[bond] law; a floe splits where its bonds fail")
    grain_size: float = _pos(1000.0, "m", "spacing of the grain seeds (a jittered square "
                             "lattice): grains of about grain_size^2 area")
    seed: int = _f(0, "1", "random seed of the seed lattice's jitter (one generator per "
                   "floe, keyed by this and the floe id)", 0)
    jitter: float = _f(0.25, "1", "largest seed displacement from its lattice point, a "
                       "fraction of grain_size", 0.0, 0.25)
    max_grains: int = _f(1_000_000, "1", "refuse a field that would have more grains than "
                         "this (before anything is built)", 1)
    fsd_min_area: float | None = _pos(None, "m^2", "smallest floe area of the fitted "
                                      "power-law exponent of the floe-size distribution; "
                                      "unset: 4 grain_size^2")


# ---- thermodynamics (issue 19, growth and melt; docs/thermodynamics.md)


@dataclass(frozen=True)
class Thermo:
    """Growth and melt of the floes: a zero-layer thermodynamic step at its own interval."""

    enabled: bool = _f(False, "-", "grow and melt the floes every thermo.interval (zero-layer "
                       "Semtner 1976 basal balance, surface and lateral melt, removal of floes "
                       "below the minimum size; docs/thermodynamics.md)")
    interval: float = _pos(3600.0, "s", "simulated time between thermodynamic steps (each "
                           "integrates one interval, the forcing held at its start)")
    air_temperature: float = _pos(258.15, "K", "air temperature T_air where no file gives it")
    air_temperature_file: str = _f("", "-", "netCDF file of a gridded air temperature in K "
                                   "(e.g. ERA5 t2m), placed by [geo], sampled at the centroids "
                                   "at each thermodynamic step; empty: air_temperature",
                                   empty_ok=True)
    air_temperature_variable: str = _f("", "-", "its variable; empty: standard_name "
                                       "air_temperature or t2m, tas, T2", empty_ok=True)
    ocean_heat_flux: float = _f(2.0, "W/m^2", "ocean heat flux F_o into the ice base where no "
                                "file gives it (> 0 melts)")
    ocean_heat_flux_file: str = _f("", "-", "netCDF file of a gridded ocean heat flux in W m-2 "
                                   "(placed by [geo]); empty: ocean_heat_flux", empty_ok=True)
    ocean_heat_flux_variable: str = _f("", "-", "its variable; empty: standard_name "
                                       "upward_sea_ice_basal_heat_flux or a common name",
                                       empty_ok=True)
    k_i: float = _pos(2.03, "W/(m K)", "thermal conductivity of the ice k_i")
    latent_heat: float = _pos(3.34e5, "J/kg", "latent heat of fusion of the ice L_f")
    t_freeze: float = _pos(271.35, "K", "freezing temperature of sea water T_f (the ice base)")
    t_melt: float = _pos(273.15, "K", "melting temperature of the ice surface T_m")
    surface_exchange: float = _nonneg(0.0, "W/(m^2 K)", "surface melt gamma (T_air - T_m) / "
                                      "(rho_i L_f) where T_air > T_m; 0: no surface melt")
    lateral_melt: str = _f("constant", "-", "lateral melt rate: constant (lateral_melt_rate) "
                           "or perovich (m1 dT^m2 of water_temperature_excess, Maykut and "
                           "Perovich 1987)", choices=("constant", "perovich"))
    lateral_melt_rate: float = _nonneg(0.0, "m/s", "constant: lateral melt rate w_lat; 0: none")
    water_temperature_excess: float = _nonneg(0.0, "K", "perovich: dT, the water temperature "
                                              "above freezing")
    lateral_m1: float = _nonneg(1.6e-6, "m/(s K^m2)", "perovich: m1 of w_lat = m1 dT^m2")
    lateral_m2: float = _nonneg(1.36, "1", "perovich: m2 of w_lat = m1 dT^m2")
    min_area: float = _nonneg(100.0, "m^2", "a floe whose area falls below this is removed "
                              "(and reported)")
    min_thickness: float = _nonneg(0.05, "m", "a floe whose thickness falls below this is "
                                   "removed (and reported)")


def _thermo_checks(cfg, source, fail):
    """The rules of [thermo] (docs/thermodynamics.md)."""
    t = cfg.thermo
    if not t.enabled:
        return
    if t.t_melt < t.t_freeze:
        fail("thermo", "t_melt", f">= thermo.t_freeze = {_num(t.t_freeze)} K")
    if t.lateral_melt == "perovich" and t.lateral_m1 > 0 and not t.water_temperature_excess > 0:
        fail("thermo", "water_temperature_excess", '> 0 when thermo.lateral_melt = "perovich"')
# ---------------------------------------------------------------- refreezing (welding)
@dataclass(frozen=True)
class Weld:
    """Refreezing: floes in contact long enough under freezing air bond (docs/refreezing.md)."""

    enabled: bool = _f(False, "-", "floes that stay in contact for weld.freezing_time_s of "
                       "freezing bond along their overlap chord (false: the paper)")
    freezing_time_s: float = _pos(3600.0, "s", "time in contact that freezes a pair together "
                                  "(at weld.reference_cooling_k below the freezing point "
                                  "when weld.air_temperature is set)")
    air_temperature: str = _f("none", "-", "freezing conditions: none (always freezing, the "
                              "freezing time alone), constant (weld.air_temperature_c), "
                              "forcing (the gridded air temperature of "
                              "thermo.air_temperature_file, in K)",
                              choices=("none", "constant", "forcing"))
    air_temperature_c: float = _f(-10.0, "degC", "air temperature of weld.air_temperature = "
                                  "constant", -100.0, 50.0)
    freezing_point_c: float = _f(-1.8, "degC", "freezing point of sea water", -10.0, 0.0)
    reference_cooling_k: float = _pos(10.0, "K", "cooling below the freezing point at which "
                                      "weld.freezing_time_s and weld.strength_time_s apply "
                                      "(the freezing clock runs at (T_f - T_air) / this)")
    strength_initial: float = _f(0.1, "1", "strength of a new bond as a fraction of "
                                 "bond.sigma_n (and C)", 0.0, 1.0, lo_open=True)
    strength_time_s: float = _nonneg(86400.0, "s", "time frozen over which a new bond "
                                     "reaches full strength (0: at once)")
    strength_law: str = _f("linear", "-", "growth of the strength with the time frozen: "
                           "linear (full at strength_time_s) or exponential (e-folding time "
                           "strength_time_s)", choices=("linear", "exponential"))
    contact_force: str = _f("kept", "-", "a welded pair's contact: kept (it keeps acting, "
                            "the weld adds tensile and shear strength) or replaced (the pair "
                            "feels the bond alone, as a bond frozen at t = 0)",
                            choices=("kept", "replaced"))


# ---------------------------------------------------------------- end refreezing (welding)


def _md(doc):
    return dict(doc=doc, units="-")


@dataclass(frozen=True)
class Config:
    """The whole configuration of a run."""

    name: str = field(default="default", metadata=_md("run name"))
    ice: Ice = field(default_factory=Ice, metadata=_md("ice material"))
    contact: Contact = field(default_factory=Contact, metadata=_md("contact law"))
    bond: Bond = field(default_factory=Bond, metadata=_md("freeze-fracture bonds"))
    drag: Drag = field(default_factory=Drag, metadata=_md("drag and Coriolis"))
    wind: Flow = field(default_factory=Flow, metadata=_md("wind field"))
    current: Flow = field(default_factory=Flow, metadata=_md("ocean current field"))
    geo: Geo = field(default_factory=Geo, metadata=_md("geographic placement and start date"))
    domain: Domain = field(default_factory=Domain, metadata=_md("basin and floe field"))
    land: Land = field(default_factory=Land, metadata=_md("coastlines and islands"))
    time: Time = field(default_factory=Time, metadata=_md("time stepping"))
    parallel: Parallel = field(default_factory=Parallel, metadata=_md("MPI decomposition"))
    output: Output = field(default_factory=Output, metadata=_md("output file"))
    grid: Gridded = field(default_factory=Gridded, metadata=_md("gridded fields"))
    thermo: Thermo = field(default_factory=Thermo, metadata=_md("growth and melt"))
    weld: Weld = field(default_factory=Weld, metadata=_md("refreezing (welding) of floes"))
    grains: Grains = field(default_factory=Grains, metadata=_md("breakable floes"))


_SECTIONS = {f.name: f.type for f in fields(Config) if f.name != "name"}
_TOP = ("name", "preset", *_SECTIONS)

# ---------------------------------------------------------------------------- presets

#: Every preset keeps the records at the first step at or after their times (the bits
#: of the figures and counts documented for them); new configurations land the step on
#: the schedule (time.land_on_schedule); `--set time.land_on_schedule=true` runs a
#: preset with records exactly every interval.
PRESET_SCHEDULE = dict(land_on_schedule=False)


def _collision():
    return Config(
        name="collision", contact=Contact(k_r=2e6), drag=Drag(enabled=False),
        domain=Domain(layout="two_squares", n_floes=2, mean_floe_area=400e6, floe_size=20e3,
                      initial_speed=1.0, walls=()),
        # dt_max: the linear spring's 3 s pulse resolved by > 100 steps (docs/model.md §6)
        time=Time(t_end=200.0, dt_max=0.02, output_interval=10.0, diagnostics_interval=0.1,
                  **PRESET_SCHEDULE),
        output=Output(path="output/collision.h5", snapshot_interval=1.0))


#: The floe-scale calibration of the field experiments (§3.2, §3.3), argued in
#: docs/model.md §7: a softer energy function (its length scale) and a ridging
#: pressure k_r h of Hibler's P* = 27.5 kPa for 1 m ice, in place of Table 2's 8 MPa.
#: The energy-conserving elastic law is pinned: the calibration was made with it
#: (docs/model.md §2, contact.elastic), and the presets keep their bits.
FIELD_CONTACT = dict(energy_length=30.0, k_r=2.75e4, elastic="energy")

#: The field presets keep the integrator they were calibrated with (and their bits):
#: their statistics agree within the ensembles' standard errors with either
#: integrator (docs/model.md §5, "The field check"); `--set time.integrator=verlet`
#: runs them with the second-order varying step.
FIELD_TIME = dict(integrator="leapfrog") | PRESET_SCHEDULE



#: §3.2's own ridging law (docs/model.md §7): the paper's packed field ridges from the
#: start under a 5 m/s wind, so the ridging pressure k_r h (1 kPa for 1 m ice) must lie
#: below the wind's load over the basin (1.6 kN/m); k_np keeps Table 2's k_np/k_r = 1/16.
RIDGING_CONTACT = FIELD_CONTACT | dict(k_r=1e3, k_np=62.5)


def _ridging():
    return Config(name="ridging", contact=Contact(**RIDGING_CONTACT),
                  wind=Flow(kind="uniform", speed=5.0, direction_deg=270.0),
                  domain=Domain(shrink=0.0),
                  time=Time(t_end=14000.0, **FIELD_TIME), output=Output(path="output/ridging.h5"))


def _shear():
    return Config(name="shear", contact=Contact(**FIELD_CONTACT),
                  bond=Bond(enabled=True, stress_scale=40.0, damping_ratio=1.0),
                  wind=Flow(kind="shear", speed=10.0, direction_deg=0.0),
                  domain=Domain(walls=("left", "right")),
                  # half the stability limit: the statistics are those of 0.1-0.2
                  # (docs/model.md §5), at 2-4 times fewer steps
                  time=Time(t_end=10000.0, dt_safety=0.5, **FIELD_TIME),
                  output=Output(path="output/shear.h5"))


def _reanalysis():
    return Config(name="reanalysis", contact=Contact(**FIELD_CONTACT),
                  wind=Flow(kind="file", path="forcing/era5_wind_fram.nc"),
                  current=Flow(kind="file", path="forcing/cmems_current_fram.nc",
                               missing="zero"),
                  geo=Geo(origin_lonlat=(-6.0, 77.0), start_date="2024-03-01T00:00:00"),
                  domain=Domain(size=(150e3, 150e3), n_floes=200, mean_floe_area=50e6,
                                shrink=0.5, walls=()),
                  drag=Drag(coriolis=True, latitude_deg=78.0),
                  time=Time(t_end=21600.0, dt_max=5.0, output_interval=3600.0,
                            diagnostics_interval=600.0, **FIELD_TIME),
                  output=Output(path="output/reanalysis.h5", snapshot_interval=3600.0))


#: The field stiffness rule of the `reanalysis_soft` preset (pdem.stiffness,
#: docs/model.md §5): typical floes closing at 0.3 m/s, twice the free drift under
#: a 10 m/s wind, stop within 1 % of their size.
SOFT_FIELD_CONTACT = dict(allowed_overlap=0.01, design_speed=0.3)


def _reanalysis_soft():
    base = _reanalysis()
    return replace(base, name="reanalysis_soft",
                   contact=replace(base.contact, **SOFT_FIELD_CONTACT),
                   time=replace(base.time, dt_max=10.0),
                   output=replace(base.output, path="output/reanalysis_soft.h5"))


#: The channel of Subzero.jl's tutorial (drivers/channel.py, docs/model.md §12): its
#: 200 km x 100 km basin, periodic in x with walls in y, its two triangular islands
#: (land/channel_islands.geojson, model-plane metres), its 5 m/s wind along the
#: channel and a 0.35 m/s current (Subzero's largest speed; pdem's shear: -0.35 m/s at
#: the lower wall to +0.35 m/s at the upper one), 300 floes seeded in the ocean at its
#: 50 % concentration, 1 m thick with its spread (lognormal, standard deviation
#: 0.144 m: that of its uniform 1 +- 0.25 m), steps of at most its 10 s through the
#: field stiffness rule (typical floes closing at 0.5 m/s stop within 1 % of their
#: size), 3.5 days (its 30,000 steps of 10 s).
CHANNEL_CONTACT = FIELD_CONTACT | dict(allowed_overlap=0.01, design_speed=0.5)


def _channel():
    n, concentration, size = 300, 0.5, (200e3, 100e3)
    ocean = size[0] * size[1] - 762.5e6  # the islands: 375 + 387.5 km^2
    mean_area = concentration * ocean / n  # 32.1 km^2
    return Config(name="channel",
                  # the stiffness rule's typical floe: the seeded floes' mean size
                  contact=Contact(**CHANNEL_CONTACT, design_floe_size=5660.0),
                  ice=Ice(thickness_law="lognormal", thickness_std=0.144),
                  wind=Flow(kind="uniform", speed=5.0, direction_deg=0.0),
                  current=Flow(kind="shear", speed=0.35, direction_deg=0.0),
                  domain=Domain(size=size, n_floes=n, concentration=concentration,
                                size_law="uniform", mean_floe_area=mean_area,
                                walls=("bottom", "top"), periodic=("x",)),
                  land=Land(path="land/channel_islands.geojson", crs="model"),
                  time=Time(t_end=300000.0, dt_max=10.0, output_interval=21600.0,
                            diagnostics_interval=600.0, **PRESET_SCHEDULE),
                  output=Output(path="output/channel.h5", snapshot_interval=3600.0))


#: The fram_strait case's model plane: polar stereographic on the Greenwich meridian
#: (true scale at 70 N), so that x runs east and y north across the strait.
FRAM_CRS = "+proj=stere +lat_0=90 +lat_ts=70 +lon_0=0 +datum=WGS84"


def _fram_strait():
    """Fram Strait between NE Greenland and Svalbard (issue 16, drivers/fram_strait.py):
    a 860 km x 600 km basin from (-560, -1450) km to (300, -850) km on FRAM_CRS (its
    lower-left corner at 21.12 W, 75.72 N), the GSHHS coasts, open sides, floes at 85 %
    concentration with areas of n(A) ~ A^-1.75 on [6, 1000] km^2, the wide sample
    forcing, Coriolis at 79 N, one day at steps of 10 s (the field stiffness rule)."""
    base = _reanalysis_soft()
    return replace(
        base, name="fram_strait",
        # the stiffness rule's typical floe: the square root of the law's mean area,
        # 47.7 km^2 (pdem.fsd.power_law_mean)
        contact=replace(base.contact, design_floe_size=6900.0),
        wind=replace(base.wind, path="forcing/era5_wind_fram_wide.nc"),
        current=replace(base.current, path="forcing/cmems_current_fram_wide.nc"),
        geo=Geo(crs=FRAM_CRS, origin_lonlat=(-21.116904664463398, 75.72242884161268),
                start_date="2024-03-01T00:00:00"),
        domain=Domain(size=(860e3, 600e3), walls=(), concentration=0.85,
                      size_law="power_law", fsd_exponent=1.75, min_floe_area=6e6,
                      max_floe_area=1e9),
        land=Land(path="land/fram_strait_gshhs_i.geojson", max_piece_size=10e3),
        drag=Drag(coriolis=True, latitude_deg=79.0),
        time=replace(base.time, t_end=86400.0, output_interval=3600.0,
                     diagnostics_interval=1800.0),
        output=Output(path="output/fram_strait.h5", snapshot_interval=3600.0))


# ------------------------------------------------ fram_winter (issue 19, a case of it all)
#: The fram_winter box: 300 km x 300 km of fram_strait's plane, its lower-left corner
#: 100 km east and 150 km north of fram_strait's (19.486 W, 77.320 N): the NE Greenland
#: coast from 77.3 N to 80 N and the East Greenland Current along it.
FRAM_WINTER_ORIGIN = (-19.486129572465757, 77.32011360948594)
#: Its bonds' compressive strength (Pa): 2 C cos(phi) / (1 - sin(phi)) for C = 100 kPa,
#: tan(phi) = 0.3 (pdem.bonds.mohr_coulomb_compressive_strength, checked by a test).
FRAM_WINTER_CRUSHING = 268806.130178211
#: Its length (days); the winter sample forcing covers four.
FRAM_WINTER_DAYS = 3


def _fram_winter():
    """Three winter days in Fram Strait with breakable floes and refreezing (issue 19,
    drivers/fram_winter.py, docs/lifecycle.md "Winter Fram Strait"): fram_strait's
    floes, coasts, Coriolis and time step in a 300 km x 300 km box along the Greenland
    coast, driven by the winter sample (forcing/era5_winter_fram.nc: two lows in turn,
    t2m; five days of current); every floe a cluster of 2 km grains bonded by the
    paper's law (sigma_n = 50 kPa, bond.stress_scale = 40 as the shear preset, Weibull
    modulus 3) that also crushes in compression at the Mohr-Coulomb uniaxial strength
    of its C and tan(theta) (a grain pair pressed together meets by contact instead of
    interpenetrating), the contact stiffness rule taken for the grains (design_floe_size
    = 2 km); welding at the forcing's 2 m temperature; no growth and melt; 3 days."""
    base = _fram_strait()
    return replace(
        base, name="fram_winter",
        # the stiffness rule's typical body: the grain (2 km), not the floe (6.9 km),
        # whose soft contacts let grains pressed on the coast overlap (a fault at 11 h)
        contact=replace(base.contact, design_floe_size=2000.0),
        # compressive_strength: pdem.bonds.mohr_coulomb_compressive_strength(C = 2 sigma_n,
        # 0.3) = 268.8 kPa; without it bonded grains on the coast interpenetrate (8.6 h)
        bond=replace(base.bond, stress_scale=40.0, damping_ratio=1.0, weibull_modulus=3.0,
                     compressive_strength=FRAM_WINTER_CRUSHING),
        wind=replace(base.wind, path="forcing/era5_winter_fram.nc"),
        current=replace(base.current, path="forcing/cmems_current_fram_winter.nc"),
        geo=replace(base.geo, origin_lonlat=FRAM_WINTER_ORIGIN),
        domain=replace(base.domain, size=(300e3, 300e3)),
        grains=Grains(enabled=True, grain_size=2000.0),
        weld=Weld(enabled=True, air_temperature="forcing"),
        thermo=replace(base.thermo, air_temperature_file="forcing/era5_winter_fram.nc"),
        time=replace(base.time, t_end=FRAM_WINTER_DAYS * 86400.0),
        output=replace(base.output, path="output/fram_winter.h5", snapshot_interval=3600.0))
# -------------------------------------------- end fram_winter


_PRESETS = {"collision": _collision, "ridging": _ridging, "shear": _shear,
            "reanalysis": _reanalysis, "reanalysis_soft": _reanalysis_soft,
            "fram_strait": _fram_strait, "channel": _channel, "fram_winter": _fram_winter}
PRESETS = tuple(_PRESETS)


def preset(name: str, source: str = "preset") -> Config:
    """The named experiment: ``collision`` (3.1), ``ridging`` (3.2), ``shear`` (3.3),
    ``reanalysis`` (gridded forcing), ``reanalysis_soft`` (the same with the field
    stiffness rule, steps of seconds), ``fram_strait`` (coasts, seeded floes) and
    ``channel`` (Subzero.jl's tutorial channel, drivers/channel.py)."""
    if not isinstance(name, str) or name not in _PRESETS:
        close = difflib.get_close_matches(str(name), PRESETS, n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise ConfigError(f"{source}: unknown preset {name!r}; {hint}known presets: "
                          f"{', '.join(PRESETS)}", key="preset", value=name, source=source)
    return _PRESETS[name]()


_preset = preset

# ---------------------------------------------------------------------- type checking


def _optional(tp):
    return typing.get_origin(tp) in (types.UnionType, typing.Union)


def _tname(tp):
    if _optional(tp):
        return _tname(_inner(tp)) + " or unset"
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"array of {_tname(args[0])}s"
        return f"array of {len(args)} {_tname(args[0])}s"
    return {float: "float", int: "integer", bool: "boolean", str: "string"}[tp]


def _vname(v):
    for t, n in ((bool, "boolean"), (int, "integer"), (float, "float"), (str, "string"),
                 ((list, tuple), "array"), (Mapping, "table")):
        if isinstance(v, t):
            return n
    return type(v).__name__


def _inner(tp):
    return next(a for a in typing.get_args(tp) if a is not type(None))


def _convert(v, tp):
    """(ok, converted): int to float, integral float to int; bool is not a number."""
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if not isinstance(v, list | tuple):
            return False, None
        if len(args) == 2 and args[1] is Ellipsis:
            args = (args[0],) * len(v)
        if len(v) != len(args):
            return False, None
        out = [_convert(x, a) for x, a in zip(v, args, strict=True)]
        return all(ok for ok, _ in out), tuple(x for _, x in out)
    if tp is bool or tp is str:
        return isinstance(v, tp), v
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False, None
    if tp is float:
        return True, float(v)
    if isinstance(v, int):
        return True, v
    return (True, int(v)) if v.is_integer() else (False, None)


def _coerce(v, tp, key, source):
    """``v`` converted to the declared type ``tp``, or a ConfigError."""
    if v is None and _optional(tp):
        return None
    if tp is str and hasattr(v, "isoformat") and not isinstance(v, str):
        v = v.isoformat()  # a TOML date-time (geo.start_date = 2024-03-01T00:00:00)
    try:
        ok, out = _convert(v, _inner(tp) if _optional(tp) else tp)
    except OverflowError as e:  # an integer too large for a float
        raise ConfigError(f"{source}: {key} = {_show(v)} is out of range: too large for a "
                          f"float", key=key, value=v, source=source) from e
    if not ok:
        raise ConfigError(f"{source}: {key} = {_show(v)} has the wrong type: expected "
                          f"{_tname(tp)}, got {_vname(v)}", key=key, value=v, source=source)
    return out

# ------------------------------------------------------------------------- validation


def _num(x):
    return f"{x:g}"


def describe_range(f) -> str:
    """The allowed values of field ``f`` in words, as in docs/config.md."""
    md, tp = f.metadata, f.type
    each = "each " if typing.get_origin(tp) is tuple else ""
    if md.get("choices"):
        names = ", ".join(f'"{c}"' for c in md["choices"])
        return f"each one of {names}, no repeats" if each else f"one of {names}"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "any text" if md.get("empty_ok") else "non-empty"
    lo, hi = md.get("lo"), md.get("hi")
    if lo is not None and hi is not None:
        a, b = "(" if md["lo_open"] else "[", ")" if md["hi_open"] else "]"
        text = f"in {a}{_num(lo)}, {_num(hi)}{b}"
    elif lo is not None:
        text = f"{'>' if md['lo_open'] else '>='} {_num(lo)}"
    elif hi is not None:
        text = f"{'<' if md['hi_open'] else '<='} {_num(hi)}"
    else:
        text = "finite" if tp is float else "any"
    if _optional(tp):
        text += ", or unset"
    return each + text


def _ok(x, md):
    if md.get("choices"):
        return x in md["choices"]
    if isinstance(x, str):
        return bool(md.get("empty_ok")) or x != ""
    if isinstance(x, bool):
        return True
    lo, hi = md.get("lo"), md.get("hi")
    return ((lo is None or (x > lo if md["lo_open"] else x >= lo))
            and (hi is None or (x < hi if md["hi_open"] else x <= hi)))


def _range_error(key, value, rule, md, source):
    return ConfigError(f"{source}: {key} = {_show(value)} is out of range: must be {rule} "
                       f"({md['doc']}, {md['units']})", key=key, value=value, source=source)


def _fields(sec):
    return {f.name: f for f in fields(_SECTIONS[sec])}


def validate(cfg: Config, source: str = "<config>") -> Config:
    """Check types, ranges and cross-field rules of ``cfg``; return it or raise ConfigError."""
    if not _coerce(cfg.name, str, "name", source):
        raise _range_error("name", cfg.name, "non-empty", fields(Config)[0].metadata, source)
    for sec, cls in _SECTIONS.items():
        obj = getattr(cfg, sec)
        if not isinstance(obj, cls):
            raise ConfigError(f"{source}: [{sec}] must be a {cls.__name__}, got {obj!r}",
                              key=sec, value=obj, source=source)
        for f in fields(obj):
            key, v = f"{sec}.{f.name}", getattr(obj, f.name)
            v = _coerce(v, f.type, key, source)
            items = v if isinstance(v, tuple) else () if v is None else (v,)
            if any(isinstance(x, float) and not math.isfinite(x) for x in items):
                raise _range_error(key, v, "finite", f.metadata, source)
            if not all(_ok(x, f.metadata) for x in items) or (
                    f.metadata["choices"] and isinstance(v, tuple) and len(set(v)) < len(v)):
                raise _range_error(key, v, describe_range(f), f.metadata, source)
    _cross_checks(cfg, source)
    return cfg


def _cross_checks(cfg, source):
    c, d, b = cfg.contact, cfg.domain, cfg.bond

    def fail(sec, name, rule):
        md = _fields(sec)[name].metadata
        raise _range_error(f"{sec}.{name}", getattr(getattr(cfg, sec), name), rule, md, source)

    if c.ridging and c.k_np <= 0:
        fail("contact", "k_np", "> 0 when contact.ridging = true")
    if c.allowed_overlap is not None and c.design_speed is None:
        raise ConfigError(f"{source}: contact.allowed_overlap = {_show(c.allowed_overlap)} "
                          f"needs contact.design_speed (m/s, the closing speed of the "
                          f"typical floe pair the stiffness rule is set for)",
                          key="contact.design_speed", value=None, source=source)
    if c.allowed_overlap is not None and c.elastic == "youngs":
        raise ConfigError(f'{source}: contact.allowed_overlap = {_show(c.allowed_overlap)} '
                          f'sets k_ne, which contact.elastic = "youngs" does not use (its '
                          f'stiffness is ice.youngs_modulus over the pair length): take '
                          f'contact.elastic = "energy" or "linear" with the stiffness rule',
                          key="contact.elastic", value="youngs", source=source)
    lx, ly = d.size
    if d.layout == "two_squares":
        if d.n_floes != 2:
            fail("domain", "n_floes", '2 when domain.layout = "two_squares"')
        if 2 * d.floe_size > lx or d.floe_size > ly:
            fail("domain", "floe_size", f"<= min(Lx / 2, Ly) = {_num(min(lx / 2, ly))}")
    for axis, sides in (("x", ("left", "right")), ("y", ("bottom", "top"))):
        on = [w for w in d.walls if w in sides]
        if axis in d.periodic and on:
            raise ConfigError(
                f"{source}: domain.periodic = {_show(d.periodic)} makes {axis} periodic, but "
                f"domain.walls = {_show(d.walls)} puts a wall on its {' and '.join(on)} "
                f"side: a periodic side has no wall; drop {', '.join(on)} from domain.walls "
                f"or {axis} from domain.periodic", key="domain.walls", value=d.walls,
                source=source)
    for side, (wu, wv) in d.wall_velocities().items():
        if side not in d.walls:
            fail("domain", f"wall_velocity_{side}", f"(0, 0): there is no {side} wall "
                 f"(domain.walls = {list(d.walls)})")
        if not (math.isfinite(wu) and math.isfinite(wv)):
            fail("domain", f"wall_velocity_{side}", "finite")
    vel = d.wall_velocities()
    for lo, hi, axis, length in (("left", "right", 0, lx), ("bottom", "top", 1, ly)):
        if lo in d.walls and hi in d.walls:
            closing = vel.get(lo, (0.0, 0.0))[axis] - vel.get(hi, (0.0, 0.0))[axis]
            if closing * cfg.time.t_end >= length:
                fail("domain", f"wall_velocity_{hi if hi in vel else lo}",
                     f"walls that stay apart until time.t_end = {_num(cfg.time.t_end)} s "
                     f"(the {lo} and {hi} walls close at {_num(closing)} m/s over "
                     f"{_num(length)} m)")
    if b.enabled and d.shrink > 0:
        fail("domain", "shrink", "0 when bond.enabled = true (a frozen cover starts closed)")
    for sec, name in (("domain", "floe_crs"), ("land", "crs")):
        spec = getattr(getattr(cfg, sec), name)
        if spec and spec != "model":
            from pyproj import CRS
            from pyproj.exceptions import CRSError

            try:
                CRS.from_user_input(spec)
            except (CRSError, TypeError, ValueError):  # ValueError: UnicodeEncodeError
                fail(sec, name, 'empty, "model" or a CRS pyproj knows (e.g. "EPSG:4326")')
    if d.layout == "file" and not d.floe_file:
        fail("domain", "floe_file", 'non-empty when domain.layout = "file"')
    if d.layout == "file" and c.allowed_overlap is not None and c.design_floe_size is None:
        raise ConfigError(f'{source}: contact.allowed_overlap = {_show(c.allowed_overlap)} '
                          f'with domain.layout = "file" needs contact.design_floe_size (m, '
                          f'the typical floe size of the stiffness rule; the domain does '
                          f'not give one for floes from a file)',
                          key="contact.design_floe_size", value=None, source=source)
    _seeding_checks(cfg, source, fail)
    _thermo_checks(cfg, source, fail)  # [thermo]
    for sec in ("wind", "current"):
        if getattr(cfg, sec).kind == "file" and not getattr(cfg, sec).path:
            fail(sec, "path", f'non-empty when {sec}.kind = "file"')
    try:
        from datetime import datetime

        datetime.fromisoformat(cfg.geo.start_date.replace("Z", ""))
    except ValueError:
        fail("geo", "start_date", "an ISO 8601 date and time, e.g. 2024-03-01T00:00:00")
    if not -90.0 <= cfg.geo.origin_lonlat[1] <= 90.0:
        fail("geo", "origin_lonlat", "latitude in [-90, 90]")
    if cfg.land.path and c.ridged_ice == "thickness" and c.ridging:
        fail("contact", "ridged_ice", '"overlap" when land.path is set (land is not cut, '
             'and a floe is not cut against land)')
    _weld_checks(cfg, fail)
    _grains_checks(cfg, fail)


def _weld_checks(cfg, fail):
    """The rules of [weld] (docs/refreezing.md)."""
    w = cfg.weld
    if not w.enabled:
        return
    if w.air_temperature == "constant" and not w.air_temperature_c < w.freezing_point_c:
        fail("weld", "air_temperature_c", f"< weld.freezing_point_c = "
             f"{_num(w.freezing_point_c)} degC (air above freezing refreezes nothing: "
             f"turn weld.enabled off)")
    if w.air_temperature == "forcing" and not cfg.thermo.air_temperature_file:
        fail("weld", "air_temperature", 'a file in thermo.air_temperature_file when "forcing" '
             '(the gridded air temperature the freezing clocks read, e.g. ERA5 t2m in K; '
             'or "constant")')
    if cfg.contact.ridged_ice == "thickness" and cfg.contact.ridging:
        fail("weld", "enabled", 'false with contact.ridged_ice = "thickness" (a welded '
             'face is anchored where ridging would move ice)')


def _grains_checks(cfg, fail):
    """[grains] (breakable floes, docs/lifecycle.md): the grain count is bounded before
    anything is built (the floes cover at most the basin)."""
    g = cfg.grains
    if not g.enabled:
        return
    lx, ly = cfg.domain.size
    most = lx * ly / g.grain_size ** 2
    if most > g.max_grains:
        fail("grains", "grain_size", f">= sqrt(Lx Ly / grains.max_grains) = "
             f"{_num(math.sqrt(lx * ly / g.max_grains))} m (the {_num(lx)} x {_num(ly)} m "
             f"basin could hold {most:.3g} grains; raise grains.max_grains to allow more)")

def _seeding_checks(cfg, source, fail):
    """The rules of the seeded fields and thickness laws (docs/seeding.md)."""
    d, ice = cfg.domain, cfg.ice

    def need(name, why):
        if getattr(d, name) is None:
            md = _fields("domain")[name].metadata
            raise ConfigError(f"{source}: domain.{name} is unset: it must be set {why} "
                              f"({md['doc']}, {md['units']})", key=f"domain.{name}",
                              value=None, source=source)

    if d.concentration is not None:
        if d.layout != "voronoi":
            fail("domain", "concentration", 'unset when domain.layout = "two_squares"')
        if d.shrink > 0:
            fail("domain", "shrink", "0 when domain.concentration is set (the concentration "
                                     "sets how far each floe is shrunk)")
        if cfg.bond.enabled:
            fail("domain", "concentration", "unset when bond.enabled = true (a frozen cover "
                                            "starts closed)")
    if d.size_law == "power_law":
        for name in ("concentration", "min_floe_area", "max_floe_area"):
            need(name, 'when domain.size_law = "power_law"')
        if d.max_floe_area <= d.min_floe_area:
            fail("domain", "max_floe_area", f"> domain.min_floe_area = {_num(d.min_floe_area)}")
        ice_area = d.concentration * d.size[0] * d.size[1]
        if d.max_floe_area > ice_area:
            fail("domain", "max_floe_area", f"<= concentration x Lx x Ly = {_num(ice_area)}")
    if ice.thickness_law != "constant" and d.layout != "voronoi":
        fail("ice", "thickness_law", '"constant" when domain.layout = "two_squares"')
    if ice.thickness_law == "lognormal" and not ice.thickness_std > 0:
        fail("ice", "thickness_std", '> 0 when ice.thickness_law = "lognormal"')
    if ice.thickness_law == "file" and not ice.thickness_file:
        fail("ice", "thickness_file", 'non-empty when ice.thickness_law = "file"')

# --------------------------------------------------------------------- dict and TOML


def _unknown(sec, key, source):
    dotted = [f"{s}.{n}" for s in _SECTIONS for n in _fields(s)]
    if sec is None:
        where, names = f"section or key {key!r}", list(_TOP)
        close = [f"[{c}]" if c in _SECTIONS else c
                 for c in difflib.get_close_matches(key, names, n=1)]
        close = close or [s for s in dotted if s.endswith("." + key)][:1]
    else:
        where, names = f"key {sec}.{key}", list(_fields(sec))
        close = [f"{sec}.{c}" for c in difflib.get_close_matches(key, names, n=1)]
        close = (close or [s for s in dotted if s.endswith("." + key)][:1]
                 or difflib.get_close_matches(f"{sec}.{key}", dotted, n=1))
    hint = f"did you mean {close[0]}?" if close else f"valid: {', '.join(names)}"
    full = key if sec is None else f"{sec}.{key}"
    return ConfigError(f"{source}: unknown {where}; {hint}", key=full, value=None, source=source)


def _merge(base, d, source):
    if not isinstance(d, Mapping):
        raise ConfigError(f"{source}: expected a table, got {_show(d)}", value=d, source=source)
    changes = {}
    for k, v in d.items():
        if k == "name":
            changes["name"] = _coerce(v, str, "name", source)
        elif k not in _SECTIONS:
            raise _unknown(None, k, source)
        elif not isinstance(v, Mapping):
            raise ConfigError(f"{source}: {k} = {_show(v)} must be a table [{k}]",
                              key=k, value=v, source=source)
        else:
            fmap, vals = _fields(k), {}
            for name, x in v.items():
                if name not in fmap:
                    raise _unknown(k, name, source)
                f = fmap[name]
                x = _coerce(x, f.type, f"{k}.{name}", source)
                vals[name] = None if f.metadata["zero_is_none"] and x == 0 else x
            changes[k] = replace(getattr(base, k), **vals)
    return replace(base, **changes)


def to_dict(cfg: Config) -> dict:
    """Nested plain dict of ``cfg`` (tuples stay tuples, unset values are None)."""
    out = {"name": cfg.name}
    for sec in _SECTIONS:
        obj = getattr(cfg, sec)
        out[sec] = {f.name: getattr(obj, f.name) for f in fields(obj)}
    return out


def from_dict(d: Mapping, source: str = "<dict>", preset: str | None = None) -> Config:
    """Config from nested dict ``d`` over a base: ``d["preset"]``, ``preset`` or the defaults.

    Missing keys keep the base value; the result is validated.
    """
    d = dict(d) if isinstance(d, Mapping) else d
    named = d.pop("preset", None) if isinstance(d, dict) else None
    if named is not None and not isinstance(named, str):
        raise ConfigError(f"{source}: preset = {_show(named)} has the wrong type: expected "
                          f"string, got {_vname(named)}", key="preset", value=named, source=source)
    if named and preset and named != preset:
        raise ConfigError(f"{source}: preset = {_show(named)} conflicts with the requested "
                          f"preset {preset!r}", key="preset", value=named, source=source)
    name = named or preset
    base = _preset(name, source) if name else Config()
    return validate(_merge(base, d, source), source)


def load(path, preset: str | None = None) -> Config:
    """Config from TOML file ``path``; ``preset`` (or the file's ``preset`` key) is the base."""
    source = str(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as e:
        raise ConfigError(f"{source}: cannot read: {e.strerror}", source=source) from e
    except ValueError as e:  # TOMLDecodeError, bad UTF-8, an integer of > 4300 digits
        raise ConfigError(f"{source}: not valid TOML: {e}", source=source) from e
    return from_dict(data, source, preset)


def loads(text: str, source: str = "<text>", preset: str | None = None) -> Config:
    """Config from TOML text (e.g. the ``config`` attribute of an output file)."""
    try:
        data = tomllib.loads(text)
    except ValueError as e:  # TOMLDecodeError, or an integer of > 4300 digits
        raise ConfigError(f"{source}: not valid TOML: {e}", source=source) from e
    return from_dict(data, source, preset)


_ESC = {'"': '\\"', "\\": "\\\\", "\n": "\\n", "\t": "\\t", "\r": "\\r", "\b": "\\b", "\f": "\\f"}


def _toml(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return '"' + "".join(_ESC.get(c) or (f"\\u{ord(c):04X}" if ord(c) < 0x20 or c == "\x7f"
                                            else c) for c in v) + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {v!r}")


def _show(v):
    try:
        return _toml(v)
    except TypeError:
        return repr(v)


def dump(cfg: Config) -> str:
    """TOML text of ``cfg``; floats by repr so ``load`` gives back the same bits.

    An unset (None) value is written as a comment only, so loading gives the default None.
    """
    lines = ["# pdem configuration; units and meaning after each value",
             f"name = {_toml(cfg.name)}"]
    for sec in _SECTIONS:
        obj = getattr(cfg, sec)
        lines += ["", f"[{sec}]"]
        for f in fields(obj):
            v, note = getattr(obj, f.name), f"# {f.metadata['units']}; {f.metadata['doc']}"
            if v is None:
                lines.append(f"# {f.name} is unset  {note}")
            else:
                try:
                    v = _coerce(v, f.type, f.name, "dump")
                except ConfigError:
                    pass
                lines.append(f"{f.name} = {_toml(v)}  {note}")
    return "\n".join(lines) + "\n"


def save(cfg: Config, path) -> Path:
    """Write ``dump(cfg)`` to ``path`` and return the path."""
    path = Path(path)
    path.write_text(dump(cfg), encoding="utf-8")
    return path


def _parse_value(text, tp):
    """A command-line value: TOML if it parses, else a bare word (comma list for arrays)."""
    try:
        parsed = tomllib.loads(f"v = {text}")
        if list(parsed) == ["v"]:
            return parsed["v"]
    except ValueError:  # TOMLDecodeError, or an integer of > 4300 digits
        pass
    word = text.strip()
    if _optional(tp) and word.lower() in ("none", "null", "unset"):
        return None
    if typing.get_origin(tp) is tuple:
        inner = word.removeprefix("[").removesuffix("]").strip()
        return [_parse_value(x.strip(), str) for x in inner.split(",")] if inner else []
    return word


def apply_overrides(cfg: Config, items: Iterable[str], source: str = "--set") -> Config:
    """``cfg`` with ``section.key=value`` items applied (values as in a TOML file)."""
    d: dict = {}
    for item in items:
        key, eq, text = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ConfigError(f"{source}: {item!r} is not of the form section.key=value",
                              value=item, source=source)
        sec, _, name = key.partition(".")
        f = _fields(sec).get(name) if sec in _SECTIONS else None
        tp = f.type if f else str
        if name:
            sub = d.setdefault(sec, {})
            if not isinstance(sub, dict):  # an earlier item set sec itself to a non-table
                raise ConfigError(f"{source}: {item!r} sets a key of {sec!r}, but an earlier "
                                  f"item set {sec} = {_show(sub)}", key=key, value=text,
                                  source=source)
            sub[name] = _parse_value(text, tp)
        else:
            d[sec] = _parse_value(text, tp)
    return validate(_merge(cfg, d, source), source)


def reference() -> list[tuple[str, str, str, str, str]]:
    """Rows (key, default, units, allowed range, meaning) for every field, as in docs."""
    rows = [("name", _toml(Config().name), "-", "non-empty", "run name")]
    for sec, cls in _SECTIONS.items():
        for f in fields(cls):
            md = f.metadata
            default = "unset" if f.default is None else _toml(f.default)
            rows.append((f"{sec}.{f.name}", default, md["units"], describe_range(f), md["doc"]))
    return rows
