"""The method in pure JAX: feature grids → scene fields → posterior → values.

Modules, in pipeline order: ``geometry`` (unit vectors, back-projection), ``likelihood``
(the RiskField network, on ``nn`` and ``inference``), ``bezier`` (its CDF), ``prior``
(object and risk LUTs and their look-up; :mod:`jaxrisk.prior` builds and edits them),
``stages`` (cell fields by the network or the centroid likelihood, grid → pixel
resampling, pixel fields), ``points``
(scene points, pooling), ``posterior`` (distance, attenuated prior, viability, risk),
``values`` (frame and trajectory statistics, exact and smooth quantiles), ``score`` (the
pure scoring function, cell-level scoring included) and ``scorer`` (its checked, jitted
wrapper; ``sharding`` splits the rollouts over devices); the pytrees ``bundle`` (model +
LUTs), ``inputs`` (frames and held objects) and ``results`` (outputs); ``config``,
``modes``, ``checks``, ``hardware``, ``chunking`` and ``budget`` (the memory budget
every count is checked against) support them.
"""
