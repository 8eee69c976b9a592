"""The synthetic world: ``sim`` (a tabletop with a known hazard ground truth, its hazard
table from the graded prior), ``demonstrator`` (its pick → place recordings) with
``own_table`` (the demonstrator's own hazard table), and ``demo`` with ``demo_plan`` (the
main job)."""

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time names load on first use
    from jaxrisk.world.demo_plan import scene_observation as scene_observation
    from jaxrisk.world.demonstrator import recording as recording
    from jaxrisk.world.sim import Box as Box
    from jaxrisk.world.sim import World as World
    from jaxrisk.world.sim import WorldConfig as WorldConfig

_API = {
    "jaxrisk.world.sim": ("Box", "World", "WorldConfig"),
    "jaxrisk.world.demonstrator": ("recording",),
    "jaxrisk.world.demo_plan": ("scene_observation",),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)
