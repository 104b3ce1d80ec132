"""FloeSet: structure-of-arrays state of the convex floe elements.

Each element is a rigid prism: centroid (x, y) (m), heading theta (rad,
counter-clockwise, 0 at build time), velocities (u, v) (m/s) and omega
(rad/s), thickness h (m). Its polygon is kept in the body frame (vertices
relative to the centroid, CSR ``offsets``/``body_verts``); world vertices are
``R(theta) @ body + (x, y)``. A plain container: mass properties only.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from pdem.fields import FLOE_ARRAYS, INT64, PER_FLOE
from pdem.geometry import FloeField, csr_mass_properties, csr_take
from pdem.kernels.polygon import csr_to_world

# PER_FLOE: the per-floe arrays, in order (pdem.fields.FLOE_ARRAYS: units, kinds, and
# where each goes); _INT: the int64 ones (gid, floe_id; all others float64)
_INT = INT64


@dataclass
class FloeSet:
    """Floe state arrays (length n) and body-frame polygons (CSR).

    gid: global id (int64); x, y: centroid (m); theta: heading (rad); u, v:
    velocity (m/s); omega: angular velocity (rad/s); h: thickness (m); area
    (m^2); mass (kg) = density*area*h; inertia (kg m^2) = density*h*J about
    the centroid; radius: bounding radius about the centroid (m); floe_id:
    parent floe (int64; pieces of one concave floe share it); shift_x, shift_y:
    the centroid in the floe's build-time body frame (m; zero until ridged ice
    moves into its thickness, pdem.ridging, and the footprint shrinks: the bonds
    keep their anchors in the build-time frame); offsets (n+1,)
    int64 and body_verts (V, 2) (m): polygons relative to the centroid;
    density (kg/m^3). The per-floe arrays are those of pdem.fields.FLOE_ARRAYS (a new
    one is declared there and here).
    """

    gid: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    u: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    h: np.ndarray
    area: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    radius: np.ndarray
    floe_id: np.ndarray
    offsets: np.ndarray
    body_verts: np.ndarray
    density: float = 920.0
    shift_x: np.ndarray | None = None
    shift_y: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.offsets) - 1
        for spec in FLOE_ARRAYS:
            name = spec.name
            if spec.default is not None and getattr(self, name) is None:
                setattr(self, name, np.full(n, spec.default))
            a = np.ascontiguousarray(getattr(self, name), dtype=spec.dtype)
            if a.shape != (n,):
                raise ValueError(f"FloeSet.{name} must have shape ({n},), got {a.shape}")
            setattr(self, name, a)
        self.offsets = np.ascontiguousarray(self.offsets, dtype=np.int64)
        self.body_verts = np.ascontiguousarray(self.body_verts, dtype=np.float64).reshape(-1, 2)
        if self.offsets[0] != 0 or self.offsets[-1] != len(self.body_verts):
            raise ValueError("offsets must start at 0 and end at len(body_verts)")
        self.density = float(self.density)

    @classmethod
    def from_field(cls, field: FloeField, density: float = 920.0, gid_start: int = 0) -> FloeSet:
        """Elements of ``field`` at rest with theta = 0; gid = gid_start + element
        index; density (kg/m^3)."""
        if not (np.isfinite(density) and density > 0):
            raise ValueError(f"density must be positive and finite, got {density!r}")
        n = field.n
        p = csr_mass_properties(field.offsets, field.verts)
        if np.any(p["area"] <= 0.0):
            bad = int(np.flatnonzero(p["area"] <= 0.0)[0])
            raise ValueError(f"element {bad} of {field.source} has non-positive area (not CCW?)")
        counts = np.diff(field.offsets)
        c = np.stack([p["cx"], p["cy"]], axis=1)
        body = field.verts - np.repeat(c, counts, axis=0)
        h = np.asarray(field.thickness, dtype=np.float64)
        z = np.zeros(n)
        return cls(
            gid=np.arange(gid_start, gid_start + n, dtype=np.int64),
            x=p["cx"],
            y=p["cy"],
            theta=z.copy(),
            u=z.copy(),
            v=z.copy(),
            omega=z.copy(),
            h=h.copy(),
            area=p["area"],
            mass=density * p["area"] * h,
            inertia=density * h * p["J"],
            radius=p["radius"],
            floe_id=field.floe_id.copy(),
            offsets=field.offsets.copy(),
            body_verts=body,
            density=density,
        )

    @property
    def n(self) -> int:
        """Number of elements."""
        return len(self.offsets) - 1

    def world_vertices(self, out: np.ndarray | None = None) -> np.ndarray:
        """World vertices (V, 2) (m), CSR with ``offsets``; written into ``out``
        (float64, C-contiguous, shape of body_verts) when given."""
        if out is None:
            out = np.empty_like(self.body_verts)
        elif out.shape != self.body_verts.shape or out.dtype != np.float64:
            raise ValueError(
                f"out must be float64 {self.body_verts.shape}, got {out.dtype} {out.shape}"
            )
        csr_to_world(self.offsets, self.body_verts, self.x, self.y, self.theta, out)
        return out

    def polygon(self, i: int) -> np.ndarray:
        """World vertices (n_i, 2) (m) of element i."""
        s, e = self.offsets[i], self.offsets[i + 1]
        c, sn = np.cos(self.theta[i]), np.sin(self.theta[i])
        b = self.body_verts[s:e]
        return np.stack(
            [self.x[i] + c * b[:, 0] - sn * b[:, 1], self.y[i] + sn * b[:, 0] + c * b[:, 1]],
            axis=1,
        )

    def kinetic_energy(self) -> float:
        """Total kinetic energy (J): sum of m(u²+v²)/2 + I ω²/2."""
        return float(
            0.5 * np.sum(self.mass * (self.u**2 + self.v**2))
            + 0.5 * np.sum(self.inertia * self.omega**2)
        )

    def copy(self) -> FloeSet:
        """A deep copy."""
        kw: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self)}
        for k, a in kw.items():
            if isinstance(a, np.ndarray):
                kw[k] = a.copy()
        return FloeSet(**kw)

    def take(self, indices: Any) -> FloeSet:
        """The elements ``indices`` (int array or boolean mask), in that order,
        with the CSR polygons rebuilt."""
        idx = np.asarray(indices)
        if idx.dtype == bool:
            if idx.shape != (self.n,):
                raise ValueError(f"mask must have shape ({self.n},), got {idx.shape}")
            idx = np.flatnonzero(idx)
        idx = idx.astype(np.int64).reshape(-1)
        off, bv = csr_take(self.offsets, self.body_verts, idx)
        kw: dict[str, Any] = {name: getattr(self, name)[idx] for name in PER_FLOE}
        return FloeSet(offsets=off, body_verts=bv, density=self.density, **kw)
