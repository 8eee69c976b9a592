"""Evaluation of a bundle against the demonstrator: the paper's two protocols.

- :func:`~jaxrisk.evaluate.value_protocol.value_protocol` (Table 1) and its ablations, on
  ``ego`` streams (a camera travelling with the held object);
- :func:`~jaxrisk.evaluate.trajectory_protocol.trajectory_protocol` (Table 2): plans
  against the demonstrator, the ``policy`` baseline (a learned policy on the same
  demonstrations, seeing the objects ``detected`` in the camera's frame) and the generic
  ``flow_policy`` (flow matching on waypoints from the same detections), rated by
  ``raters`` and compared by ``dtw``; ``recorded`` runs it on your own recordings;
- ``learners``: a bundle and the policy trained on the same first N demonstrations
  (cached by content), and ``curve``: the trajectory protocol against N, on scenes of
  seen and of unseen categories;
- ``closed_loop``: :func:`~jaxrisk.evaluate.closed_loop.closed_loop_protocol`, planning
  on imagined frames in the loop, on the trajectory scenes as they are and with an object
  moving across the carry, against MPPI on the first frame's map and the straight line;
- ``scenes``: the held-out scenes both use; ``bootstrap``: their paired 95 % intervals;
- ``run``: :func:`~jaxrisk.evaluate.run.evaluate_bundle`, both, written as one output set
  with ``outputs`` (tables, CSVs, pictures) and ``report_page`` (report.html)
  (``jaxrisk evaluate``).
"""

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time names load on first use
    from jaxrisk.evaluate.closed_loop import ClosedLoopProtocol as ClosedLoopProtocol
    from jaxrisk.evaluate.curve import demonstration_curve as demonstration_curve
    from jaxrisk.evaluate.recorded import project_carries as project_carries
    from jaxrisk.evaluate.run import evaluate_bundle as evaluate_bundle
    from jaxrisk.evaluate.trajectory_protocol import TrajectoryProtocol as TrajectoryProtocol
    from jaxrisk.evaluate.value_protocol import ValueProtocol as ValueProtocol

_API = {
    "jaxrisk.evaluate.closed_loop": ("ClosedLoopProtocol",),
    "jaxrisk.evaluate.run": ("evaluate_bundle",),
    "jaxrisk.evaluate.recorded": ("project_carries",),
    "jaxrisk.evaluate.trajectory_protocol": ("TrajectoryProtocol",),
    "jaxrisk.evaluate.value_protocol": ("ValueProtocol",),
    "jaxrisk.evaluate.curve": ("demonstration_curve",),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)
