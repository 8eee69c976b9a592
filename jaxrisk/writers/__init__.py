"""Outputs: ``atomic`` (the one atomic writer; every file goes through it, output sets are
swapped in whole), ``names`` (portable, unique file-name parts), ``results`` (values CSV,
ranking JSON, images NPZ), ``recording_outputs`` (a scored recording's output set),
``media`` and ``pictures`` (PNG images with colour bars and legends, plots), ``ply`` and
``maps`` (point clouds, risk maps and α-buffer meshes), ``plans``, ``corridors`` and
``corridor_picture`` (plans as files), ``plan_set`` (a plan's output set, written whole),
``costmaps`` (costmaps as robots consume them), ``recording`` (recordings of
demonstrations in the project's format), ``rerun_log`` (a run as a Rerun recording),
``html`` (self-contained HTML pages), ``text`` (user strings shown with control
characters spelled out), ``progress`` (bars on stderr and progress records of long work).
"""

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time names load on first use
    from jaxrisk.writers.atomic import atomic_directory as atomic_directory
    from jaxrisk.writers.atomic import write_atomic as write_atomic
    from jaxrisk.writers.atomic import write_json as write_json
    from jaxrisk.writers.costmaps import export_costmap as export_costmap
    from jaxrisk.writers.maps import export_map as export_map
    from jaxrisk.writers.media import plot_curves as plot_curves
    from jaxrisk.writers.media import write_png as write_png
    from jaxrisk.writers.ply import read_ply as read_ply
    from jaxrisk.writers.ply import write_ply as write_ply
    from jaxrisk.writers.progress import bar as bar
    from jaxrisk.writers.progress import set_bars as set_bars
    from jaxrisk.writers.rerun_log import ChunkLogger as ChunkLogger
    from jaxrisk.writers.rerun_log import RerunLog as RerunLog
    from jaxrisk.writers.results import write_result as write_result

_API = {
    "jaxrisk.writers.atomic": ("atomic_directory", "write_atomic", "write_json"),
    "jaxrisk.writers.results": ("write_result",),
    "jaxrisk.writers.maps": ("export_map",),
    "jaxrisk.writers.costmaps": ("export_costmap",),
    "jaxrisk.writers.rerun_log": ("ChunkLogger", "RerunLog"),
    "jaxrisk.writers.progress": ("bar", "set_bars"),
    "jaxrisk.writers.ply": ("read_ply", "write_ply"),
    "jaxrisk.writers.media": ("plot_curves", "write_png"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)
