"""The semantic prior h(φ) = P(safe | held, scene) and everything that makes or changes it.

The tables themselves and their jitted look-up are :mod:`jaxrisk.core.prior` (the scoring
program needs them); this package builds and edits them:

- ``ratings`` reads a ratings CSV (``object_a, object_b, rating_1_unsafe_5_safe, reason``;
  jaxrisk's own or the original authors') into a risk LUT;
- ``grades`` is the graded offline table (hazard degrees per category and readable rules),
  with ``attributes``, the categories' hazard attributes and support surfaces;
- ``build`` rates held × scene pairs the paper's way: ``prompts`` to an ``llm`` endpoint,
  answers kept in a ``cache`` so a rerun resumes;
- ``rules`` bounds or sets pairs' ratings in place of retraining, and ``edits`` reads rule
  files and keeps a bundle's edit log;
- ``calibration`` learns the table from demonstrations (how close the demonstrator came).

The commands are ``jaxrisk prior build | list-objects | show | diff | set``.
"""
