"""The training side: demonstrations → trained bundles (installed as ``jaxrisk.train``).

``trajectories`` (pick → place runs, central objects, distances) → ``targets`` (CDFs and
exact Bézier fits) → ``dataset`` (feature pairs, splits) → ``fit`` (optax training) with
``checkpoints`` (orbax) → ``luts`` (object and risk LUTs) → ``pipeline`` (end to end);
``evaluate`` scores a likelihood against the synthetic ground truth; ``run`` and
``build_default`` are the ``jaxrisk train`` / ``jaxrisk build-default`` commands.
"""
