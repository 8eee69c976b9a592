"""The training side: demonstrations → trained bundles (installed as ``jaxrisk.train``).

``trajectories`` (pick → place runs, central objects, distances) → ``targets`` (CDFs and
exact Bézier fits) → ``dataset`` (feature pairs, splits) → ``fit`` (optax training) with
``checkpoints`` (orbax), or ``ensemble`` (K networks as one vmapped program) → ``luts``
(object and risk LUTs) → ``pipeline`` (end to end), keeping a ``replay`` sample;
``adapt`` (the likelihood's continuation on new pairs, with ``adapt_config``, its
settings, light for the command's parser) and ``adapt_bundle`` (a bundle adapted to new
demonstrations); ``hazard_metrics`` scores a likelihood against the
synthetic ground truth; the
semantic prior the paper's way: ``prior_build`` (``prompts`` to an ``llm``, answers in
``prior_cache``), and learned from the demonstrations: ``prior_calibration``. The
commands are ``jaxrisk train``, ``adapt`` and ``build-default``.
"""
