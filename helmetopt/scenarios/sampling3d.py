"""Random 3-D impacts for Monte Carlo sweeps of the 3-D impactor (docs/model.md section 16.10).

Impact ``i`` of a seed: its speed is the planar sampler's impact ``i``
(:func:`~helmetopt.scenarios.sampling.draw_speeds`: the same key, the same truncated
log-normal), and its strike point and ram travel come from four more uniforms of its
own key folded once more, ``fold_in(fold_in(key(seed), i), 1)``. So the impact depends
on the seed and its index alone: a sweep's chunk size and process count change which
impacts are drawn together, never what they are.

The draw (ASSUMED, not fitted to on-field data; :class:`Impact3DDistribution`): the
struck point on the shell's outer surface (the head ellipsoid grown by the liner and
shell, ``helmetopt/data/nfl_impactor3d.toml``) lies on a ray from the surface's centre
whose direction is uniform over the solid angle of the exposed shell (azimuth uniform,
sine of the elevation uniform between the bounds); the ram's travel lies within a cone
about the inward surface normal there, uniform over the cone's solid angle, its tilt's
azimuth uniform. Every strike is on the shell (no facemask share).
"""

from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._validate import InputError
from .impactor3d_build import load_impactor3d_data, mount_orientations, skull_mass_kg
from .sampling import DRAW_BLOCK, ImpactDistribution, by_blocks, check_impact_range, draw_speeds

GEOMETRY_UNIFORMS = 4
"""Uniforms per impact for its geometry: azimuth, elevation, tilt, tilt azimuth."""


@dataclass(frozen=True)
class Impact3DDistribution:
    """Random 3-D impacts: ASSUMED, not fitted to any data set (module docstring).

    ``speeds``: the planar sweep's speed law (its location weights are not used: the
    3-D draw picks a point on the shell instead of a location). Strike points: rays from
    the outer surface's centre (0.02 m above the CG) at elevations
    ``min_elevation_deg .. max_elevation_deg`` above its horizontal plane, every
    azimuth, uniform over that solid angle (default -30 to 90 deg: the NFL shell
    locations strike at -17 to -25 deg, the crown at 90; the face opening is not cut
    out). Travel: within ``max_obliquity_deg`` of the inward surface normal (default
    30 deg: the eight NFL locations' lines lie 14.5-26.6 deg off the normal at their
    strike points). docs/model.md section 16.10.
    """

    speeds: ImpactDistribution = field(default_factory=ImpactDistribution)
    min_elevation_deg: float = -30.0
    max_elevation_deg: float = 90.0
    max_obliquity_deg: float = 30.0

    def __post_init__(self):
        if not -90.0 <= self.min_elevation_deg < self.max_elevation_deg <= 90.0:
            raise InputError(
                f"strike elevations must satisfy -90 <= min < max <= 90 deg, got {self.min_elevation_deg} and "
                f"{self.max_elevation_deg}"
            )
        if not 0.0 <= self.max_obliquity_deg < 90.0:
            raise InputError(f"the largest obliquity must be in 0..90 deg (exclusive), got {self.max_obliquity_deg}")

    def record(self) -> dict:
        """The distribution for a sweep's JSON output."""
        s = self.speeds
        return {
            "note": "ASSUMED distribution, not fitted to on-field data (docs/model.md section 16.10)",
            "median_speed_m_s": s.median_speed_m_s,
            "log_speed_sd": s.log_speed_sd,
            "min_speed_m_s": s.min_speed_m_s,
            "max_speed_m_s": s.max_speed_m_s,
            "strike_points": "uniform over the solid angle of the shell's outer surface seen from its centre, "
            f"elevation {self.min_elevation_deg:g} to {self.max_elevation_deg:g} deg",
            "travel": f"uniform over the solid angle within {self.max_obliquity_deg:g} deg of the inward normal",
            "facemask_fraction": 0.0,
        }


class RandomImpacts3D(eqx.Module):
    """A batch of random 3-D impacts (leading axis: the impact): the ram's speed
    [m/s], its travel (unit, head axes), the struck point on the shell's outer surface
    [m] from the head CG (head axes), the head's mounted orientation (quaternion, head
    axes to world, sending the travel to world x) and THIM's skull mass [kg] for the
    travel."""

    speed_m_s: Float[Array, " n"]
    direction: Float[Array, "n 3"]
    strike_point_m: Float[Array, "n 3"]
    mount_orientation: Float[Array, "n 4"]
    skull_mass_kg: Float[Array, " n"]


@jax.jit
def _geometry_block(seed, first):
    """:data:`GEOMETRY_UNIFORMS` uniforms of impacts ``first .. first + DRAW_BLOCK - 1``,
    each from ``fold_in(fold_in(key(seed), index), 1)``."""
    indices = first + jnp.arange(DRAW_BLOCK, dtype=jnp.uint32)
    keys = jax.vmap(jax.random.fold_in, in_axes=(None, 0))(jax.random.key(seed), indices)
    return (
        jax.vmap(lambda key: jax.random.uniform(jax.random.fold_in(key, 1), (GEOMETRY_UNIFORMS,), dtype=jnp.float64))(
            keys
        ),
    )


def outer_surface(data: dict) -> tuple[np.ndarray, np.ndarray]:
    """The shell's outer surface: semi-axes [m] (the head ellipsoid's plus the liner and
    shell) and centre [m] from the head CG (head axes), as the NFL strikes use it."""
    head = data["head"]
    semi_axes = np.asarray(head["surface_semi_axes_m"], float) + float(data["shell"]["liner_and_shell_m"])
    return semi_axes, np.asarray(head["surface_centre_m"], float)


def strikes_from_uniforms(
    uniforms: np.ndarray, distribution: Impact3DDistribution, data: dict
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Struck points [m], outward normals there and ram travels (head axes), one per
    row of ``uniforms`` (n x :data:`GEOMETRY_UNIFORMS`, in [0, 1)), by the module's draw."""
    semi_axes, centre = outer_surface(data)
    u = np.asarray(uniforms, float)
    azimuth = 2 * np.pi * u[:, 0]
    low, high = np.sin(np.radians([distribution.min_elevation_deg, distribution.max_elevation_deg]))
    elevation = np.arcsin(low + (high - low) * u[:, 1])
    ray = np.stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)], 1)
    reach = 1.0 / np.sqrt(np.sum((ray / semi_axes) ** 2, axis=1, keepdims=True))
    point = centre + reach * ray
    normal = reach * ray / semi_axes**2
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    # Tilt: cos uniform on [cos(max), 1] is uniform over the cone's solid angle.
    cos_tilt = 1.0 - u[:, 2] * (1.0 - np.cos(np.radians(distribution.max_obliquity_deg)))
    sin_tilt = np.sqrt(np.maximum(0.0, 1.0 - cos_tilt**2))
    # A tangent basis at the point: any vector not along the normal, made orthogonal.
    helper = np.where(np.abs(normal[:, 2:]) < 0.9, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    first = np.cross(helper, normal)
    first /= np.linalg.norm(first, axis=1, keepdims=True)
    second = np.cross(normal, first)
    turn = 2 * np.pi * u[:, 3]
    tangent = np.cos(turn)[:, None] * first + np.sin(turn)[:, None] * second
    travel = -(cos_tilt[:, None] * normal + sin_tilt[:, None] * tangent)
    return point, normal, travel


def sample_impacts3d(
    num_samples: int, seed: int, distribution: Impact3DDistribution, first: int = 0, data: dict | None = None
) -> RandomImpacts3D:
    """Impacts ``first .. first + num_samples - 1`` of ``seed`` (0 .. 2^32 - 1) by the
    module's draw on the shell of ``data`` (default: the built-in 3-D impactor file).
    Impact ``i`` depends on ``seed`` and ``i`` only."""
    data = load_impactor3d_data() if data is None else data
    check_impact_range(seed, first, num_samples)
    (uniforms,) = by_blocks(_geometry_block, seed, first, num_samples)
    point, _, travel = strikes_from_uniforms(uniforms, distribution, data)
    return RandomImpacts3D(
        speed_m_s=jnp.asarray(draw_speeds(num_samples, seed, distribution.speeds, first)),
        direction=jnp.asarray(travel),
        strike_point_m=jnp.asarray(point),
        mount_orientation=jnp.asarray(mount_orientations(travel)),
        skull_mass_kg=jnp.asarray(skull_mass_kg(travel)),
    )
