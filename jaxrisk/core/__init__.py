"""The method in pure JAX: feature grids → scene fields → posterior → values.

Modules, in pipeline order: ``geometry`` (unit vectors, back-projection), ``likelihood``
(the RiskField network, on ``nn`` and ``inference``), ``bezier`` (its CDF), ``prior``
(object and risk LUTs; ``prior_rules`` edits them), ``centroids`` (nearest-centroid
likelihood), ``stages`` (cell and pixel fields), ``points`` (scene points, pooling),
``posterior`` (distance, attenuated prior, viability, risk), ``quantile`` and ``values``
(frame and trajectory statistics), ``score`` (the pure scoring function; ``cell_scoring``
for one point per cell) and ``scorer`` (its checked, jitted wrapper; ``sharding`` splits
the rollouts over devices); the pytrees ``bundle`` (model + LUTs), ``inputs`` (frames and
held objects) and ``results`` (outputs); ``config``, ``modes``, ``checks``, ``hardware``,
``resize`` and ``chunking`` support them.
"""
