"""Risk maps: a static scene scored once, then queried for any held-object position.

``riskmap`` (the :class:`RiskMap` pytree, :func:`build_risk_map_unchecked`: everything of an
observation but the held object's position, pure and jittable) → ``build``
(:func:`build_risk_map`: host checks, one jitted build, compaction) → ``query`` (frame and
trajectory values of held positions, rankings, the sharded query) → ``radius`` and
``buffer`` (α-buffer radii and the clearance to their union) → ``costmap`` and
``costmap_build`` (the map's value on a regular grid, queried by trilinear interpolation);
``fields`` (the used points with their risk and α-ball radius, for display and export).
"""

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time names load on first use
    from jaxrisk.maps.buffer import Buffer as Buffer
    from jaxrisk.maps.buffer import buffer_radii as buffer_radii
    from jaxrisk.maps.buffer import clearance as clearance
    from jaxrisk.maps.buffer import trajectory_clearance as trajectory_clearance
    from jaxrisk.maps.build import build_risk_map as build_risk_map
    from jaxrisk.maps.costmap import CostMap as CostMap
    from jaxrisk.maps.costmap import costmap_frame_values as costmap_frame_values
    from jaxrisk.maps.costmap import costmap_trajectory_values as costmap_trajectory_values
    from jaxrisk.maps.costmap_build import build_costmap as build_costmap
    from jaxrisk.maps.fields import map_point_fields as map_point_fields
    from jaxrisk.maps.query import StepValues as StepValues
    from jaxrisk.maps.query import map_frame_values as map_frame_values
    from jaxrisk.maps.query import map_trajectory_values as map_trajectory_values
    from jaxrisk.maps.query import sharded_map_values as sharded_map_values
    from jaxrisk.maps.radius import radius_at as radius_at
    from jaxrisk.maps.riskmap import Observation as Observation
    from jaxrisk.maps.riskmap import PointSet as PointSet
    from jaxrisk.maps.riskmap import RiskMap as RiskMap
    from jaxrisk.maps.riskmap import build_risk_map_unchecked as build_risk_map_unchecked
    from jaxrisk.maps.riskmap import compact as compact

_API = {
    "jaxrisk.maps.riskmap": (
        "Observation",
        "PointSet",
        "RiskMap",
        "build_risk_map_unchecked",
        "compact",
    ),
    "jaxrisk.maps.build": ("build_risk_map",),
    "jaxrisk.maps.query": (
        "StepValues",
        "map_frame_values",
        "map_trajectory_values",
        "sharded_map_values",
    ),
    "jaxrisk.maps.buffer": ("Buffer", "buffer_radii", "clearance", "trajectory_clearance"),
    "jaxrisk.maps.radius": ("radius_at",),
    "jaxrisk.maps.costmap": ("CostMap", "costmap_frame_values", "costmap_trajectory_values"),
    "jaxrisk.maps.costmap_build": ("build_costmap",),
    "jaxrisk.maps.fields": ("map_point_fields",),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)
