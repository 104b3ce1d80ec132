"""Scalar forcing of the thermodynamics: air temperature and ocean heat flux.

Each is a constant or a gridded field read from one CF/netCDF file as the wind is
(pdem.forcing.reader, pdem.forcing.scalar): latitude/longitude or projected x/y axes,
a CF time axis, placed by [geo]; each rank holds the box its floes need and the
two time slices that bracket the time asked for (pdem.forcing.gridded.GriddedFlow),
bilinear in space and linear in time (pdem.kernels.interp), so the values do not
depend on the rank. docs/thermodynamics.md.
"""

from __future__ import annotations

import numpy as np

from pdem.forcing.grid import Grid
from pdem.forcing.gridded import GriddedFlow
from pdem.forcing.reader import ForcingError
from pdem.forcing.scalar import open_scalar

__all__ = ["QUANTITIES", "ScalarField", "scalar_from_config"]

#: The scalar fields the thermodynamics reads: (what, CF standard_name, common
#: names, variable key, file key, units -> factor, units in words).
QUANTITIES = {
    "air_temperature": (
        "air temperature", "air_temperature", ("t2m", "tas", "T2", "t2", "air_temperature"),
        "thermo.air_temperature_variable", "thermo.air_temperature_file",
        {"K": 1.0, "kelvin": 1.0, "Kelvin": 1.0, "degK": 1.0}, "a temperature in kelvin"),
    "ocean_heat_flux": (
        "ocean heat flux", "upward_sea_ice_basal_heat_flux",
        ("ocean_heat_flux", "fbot", "hfbot", "sihfbot", "F_ocean"),
        "thermo.ocean_heat_flux_variable", "thermo.ocean_heat_flux_file",
        {"W m-2": 1.0, "W/m2": 1.0, "W m**-2": 1.0, "W/m^2": 1.0, "W m^-2": 1.0},
        "a heat flux in W m-2"),
}


class ScalarField:
    """A scalar (K or W m-2) at model-plane points: a constant, or a gridded field.

    constant: the value where there is no file; field: a GriddedFlow whose two
    components are the file's variable (native: not rotated)."""

    def __init__(self, constant: float, field: GriddedFlow | None = None,
                 what: str = "") -> None:
        self.constant = float(constant)
        self.field = field
        self.what = what
        self._scratch = np.empty(0)

    def sample(self, x: np.ndarray, y: np.ndarray, t: float, out: np.ndarray) -> None:
        """out[:] = the value at the points (x, y) (m) at time t (s)."""
        if self.field is None or out.size == 0:
            out[:] = self.constant
            return
        if self._scratch.shape[0] < out.size:
            self._scratch = np.empty(out.size + out.size // 4)
        self.field.sample(x, y, t, out, self._scratch[: out.size])

    def check(self, x: np.ndarray, y: np.ndarray, t_start: float, t_end: float) -> None:
        """The ForcingError of a later step, now: the file's time range covers
        [t_start, t_end], its grid covers the points, no value under them is missing."""
        if self.field is not None:
            self.field.check(x, y, t_start, t_end)


def scalar_from_config(thermo, geo, quantity: str) -> ScalarField:
    """The air temperature or ocean heat flux (QUANTITIES) of a [thermo] section,
    placed by a [geo] section: its constant, or its file when one is named. Raises
    ForcingError naming the file and variable."""
    spec = QUANTITIES[quantity]
    path = getattr(thermo, f"{quantity}_file")
    constant = getattr(thermo, quantity)
    if not path:
        return ScalarField(constant, None, spec[0])
    variable = getattr(thermo, f"{quantity}_variable")
    ff = open_scalar(path, variable, start_date=geo.start_date, quantity=spec)
    if not ff.geographic and not ff.crs_attrs:
        raise ForcingError(f"{ff.label}: {ff.u_name} is on a projected grid without a CRS "
                           f"(no CF grid_mapping variable): add one to the file",
                           path=ff.label, variable=ff.u_name)
    grid = Grid.from_field(ff, crs=geo.crs, origin_lonlat=tuple(geo.origin_lonlat))
    return ScalarField(constant, GriddedFlow(ff, grid, name=spec[0], native=True), spec[0])
