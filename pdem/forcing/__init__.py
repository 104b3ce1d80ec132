"""Air and water velocity fields sampled at floe positions.

The simulation holds one :class:`Flow` for the wind and one for the ocean current
and, every step, asks each for the fluid velocity at the floe centroids::

    wind.sample(floes.x, floes.y, t, u_air, v_air)   # writes into u_air, v_air

Modules, one job each:

* ``flow`` — the interface and :class:`RampedFlow`;
* ``synthetic`` — the analytic fields (:class:`UniformFlow`, :class:`ShearFlow`,
  :class:`ZeroFlow`) and their in-memory Datasets;
* ``reader`` — opening CF/netCDF files lazily (:func:`open_field`, :class:`ForcingError`);
* ``grid`` — axes, CRS, the map from the model plane and the vector rotation;
* ``gridded`` — :class:`GriddedFlow`, per-rank boxes and time slices, the Numba
  interpolation (pdem.kernels.interp);
* ``build`` — :func:`flow_from_config`.

Conventions and formulas: ``docs/forcing.md``.
"""

from pdem.forcing.build import flow_from_config, gridded
from pdem.forcing.flow import Flow, RampedFlow, unit_vector
from pdem.forcing.grid import Grid, model_crs
from pdem.forcing.gridded import GriddedFlow
from pdem.forcing.reader import ForcingError, open_field
from pdem.forcing.synthetic import ShearFlow, UniformFlow, ZeroFlow, synthetic_dataset

__all__ = [
    "Flow", "ForcingError", "Grid", "GriddedFlow", "RampedFlow", "ShearFlow", "UniformFlow",
    "ZeroFlow", "flow_from_config", "gridded", "model_crs", "open_field", "synthetic_dataset",
    "unit_vector",
]
