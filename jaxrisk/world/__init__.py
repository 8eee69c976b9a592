"""The synthetic world: ``sim`` (a tabletop with a known hazard ground truth, its hazard
table from the graded prior), ``demonstrator`` (its pick → place recordings) with
``own_table`` (the demonstrator's own hazard table), ``model`` (its world model in JAX:
imagined frames of candidate actions, for planners on imagined frames), ``demo`` with
``demo_plan`` (the main job) and ``demo_loop`` (the closed loop on imagined frames past a
moving object, ``jaxrisk demo --world-model``)."""

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time names load on first use
    from jaxrisk.world.demo_plan import scene_observation as scene_observation
    from jaxrisk.world.demonstrator import recording as recording
    from jaxrisk.world.model import Camera as Camera
    from jaxrisk.world.model import Imagined as Imagined
    from jaxrisk.world.model import Imperfection as Imperfection
    from jaxrisk.world.model import SceneState as SceneState
    from jaxrisk.world.model import advance as advance
    from jaxrisk.world.model import imagine as imagine
    from jaxrisk.world.model import world_model as world_model
    from jaxrisk.world.sim import Box as Box
    from jaxrisk.world.sim import World as World
    from jaxrisk.world.sim import WorldConfig as WorldConfig

_API = {
    "jaxrisk.world.sim": ("Box", "World", "WorldConfig"),
    "jaxrisk.world.demonstrator": ("recording",),
    "jaxrisk.world.demo_plan": ("scene_observation",),
    "jaxrisk.world.model": (
        "Camera",
        "Imagined",
        "Imperfection",
        "SceneState",
        "advance",
        "imagine",
        "world_model",
    ),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)
