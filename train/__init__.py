"""The training side: demonstrations → trained bundles (installed as ``jaxrisk.train``).

``trajectories`` (pick → place runs, central objects, distances) → ``targets`` (CDFs and
exact Bézier fits) → ``dataset`` (feature pairs, splits) → ``fit`` (optax training) with
``checkpoints`` (orbax), or ``ensemble`` (K networks as one vmapped program) →
``object_lut`` (k-means centroids; the risk LUT comes from :mod:`jaxrisk.prior`) →
``pipeline`` (end to end), keeping a ``replay`` sample; ``adapt`` (the likelihood's
continuation on new pairs, with ``adapt_config``, its settings, light for the command's
parser) and ``adapt_bundle`` (a bundle adapted to new demonstrations); ``hazard_metrics``
scores a likelihood against the synthetic ground truth. The commands are ``jaxrisk
train``, ``adapt`` and ``build-default``.
"""

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time names load on first use
    from jaxrisk.train.adapt import adapt_likelihood as adapt_likelihood
    from jaxrisk.train.adapt_config import AdaptConfig as AdaptConfig
    from jaxrisk.train.ensemble import spread as spread
    from jaxrisk.train.ensemble import train_ensemble as train_ensemble
    from jaxrisk.train.fit import TrainConfig as TrainConfig
    from jaxrisk.train.fit import train as train
    from jaxrisk.train.object_lut import build_object_lut as build_object_lut
    from jaxrisk.train.pipeline import build_default as build_default
    from jaxrisk.train.pipeline import train_on_recordings as train_on_recordings
    from jaxrisk.train.pipeline import world_bundle as world_bundle
    from jaxrisk.train.replay import read_replay as read_replay

_API = {
    "jaxrisk.train.pipeline": ("build_default", "train_on_recordings", "world_bundle"),
    "jaxrisk.train.fit": ("TrainConfig", "train"),
    "jaxrisk.train.ensemble": ("spread", "train_ensemble"),
    "jaxrisk.train.adapt": ("adapt_likelihood",),
    "jaxrisk.train.adapt_config": ("AdaptConfig",),
    "jaxrisk.train.replay": ("read_replay",),
    "jaxrisk.train.object_lut": ("build_object_lut",),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)
