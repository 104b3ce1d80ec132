"""Ice area flux through a gate (pdem.gates): floes translated across a gate."""

import numpy as np
import pytest

from pdem.gates import crossings, gate_flux
from pdem.geometry import voronoi_field

GATE = (50e3, 20e3, 50e3, 80e3)  # a vertical gate x = 50 km, 20 <= y <= 80 km (a → b up)


def test_a_uniform_drift_moves_the_area_whose_centroids_pass_the_gate():
    """A field drifting at u = +0.1 m/s for 40 snapshots 5,000 s apart: the net area is
    that of the floes whose centroids start within u T upstream of the gate line and
    between its ends (counted independently, by position), positive going left → right
    of a → b (here: +x, since a → b points up)."""
    field = voronoi_field(domain=(100e3, 100e3), n_floes=400, thickness=1.0, seed=3)
    mp = field.mass_properties()
    area, cx, cy = mp["area"], mp["cx"], mp["cy"]
    u, t = 0.1, np.arange(41) * 5000.0
    x = cx[None, :] + u * t[:, None]
    y = np.broadcast_to(cy, x.shape)
    res = gate_flux(GATE, t, x, y, area)
    inside = (cy >= 20e3) & (cy <= 80e3)
    upstream = (cx < 50e3) & (cx + u * t[-1] >= 50e3)
    # a centroid that lands exactly on the line has not crossed yet
    landed = cx + u * t[-1] == 50e3
    expect = area[inside & upstream & ~landed].sum()
    assert res.cumulative[-1] == pytest.approx(expect, rel=1e-12)
    assert res.cumulative[-1] > 0.0 and np.all(res.flux >= 0.0)
    assert res.n_crossings.sum() == np.count_nonzero(inside & upstream & ~landed)
    # over 20 km of drift (about 50 floes) the flux is about concentration (1) × speed ×
    # gate length
    assert res.flux.mean() == pytest.approx(u * 60e3, rel=0.2)


def test_the_sign_follows_the_direction_and_the_gate_ends_bound_it():
    x0 = np.array([49e3, 51e3, 49e3, 49e3])
    y0 = np.array([50e3, 50e3, 10e3, 90e3])
    x1 = np.array([51e3, 49e3, 51e3, 51e3])
    np.testing.assert_array_equal(crossings(GATE, x0, y0, x1, y0), [1, -1, 0, 0])
    # a move along the line is no crossing; ending on it is not yet one
    np.testing.assert_array_equal(
        crossings(GATE, np.array([50e3, 49e3]), np.array([30e3, 40e3]),
                  np.array([50e3, 50e3]), np.array([40e3, 40e3])), [0, 0])


def test_absent_floes_are_not_counted_and_shapes_are_checked():
    t = np.array([0.0, 10.0])
    x = np.array([[49e3, np.nan], [51e3, 51e3]])
    y = np.full((2, 2), 50e3)
    res = gate_flux(GATE, t, x, y, np.array([2.0, 3.0]))
    assert res.cumulative[-1] == 2.0
    with pytest.raises(ValueError, match="T = 2"):
        gate_flux(GATE, t, x[:1], y[:1], np.ones(2))
