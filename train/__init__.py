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
