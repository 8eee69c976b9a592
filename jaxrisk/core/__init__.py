"""The method in pure JAX: feature grids → scene fields → posterior → values.

Modules, in pipeline order: ``geometry`` (unit vectors, back-projection), ``likelihood``
(the RiskField network), ``bezier`` (its CDF), ``prior`` (object and risk LUTs),
``stages`` (cell and pixel fields), ``posterior`` (distance, attenuated prior, viability,
risk), ``radius`` (buffer radii), ``values`` (frame and trajectory statistics), ``score``
(the pure scoring function) and ``scorer`` (its checked, jitted wrapper); the pytrees
``bundle`` (model + LUTs), ``batch`` (inputs) and ``results`` (outputs); ``config``,
``modes``, ``checks``, ``nn``, ``resize`` and ``chunking`` support them.
"""
