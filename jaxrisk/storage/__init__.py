"""Models on disk: ``bundles`` (a :class:`~jaxrisk.ModelBundle` with orbax, sealed and
checksummed by ``integrity``; ``trees`` for nested arrays), ``interop`` and ``original``
(the original authors' PyTorch checkpoints and their ``lut_model/``), ``keys`` (the one
report of a checkpoint that does not fit its model) and ``shipped`` (what ships with the
package: the 338 categories, the offline prior's data files, the embedded default bundle).
"""
