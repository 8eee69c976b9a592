"""Risk maps: a static scene scored once, then queried for any held-object position.

``riskmap`` (the :class:`RiskMap` pytree, :func:`build_map`: everything of an observation
but the held object's position) → ``build`` (:func:`risk_map`: host checks, one jitted
build, compaction) → ``query`` (frame and trajectory values of held positions, rankings,
the sharded query) → ``radius`` and ``buffer`` (α-buffer radii and the clearance to their
union) → ``costmap`` and ``costmap_build`` (the map's value on a regular grid, queried by
trilinear interpolation); ``fields`` (the used points with their risk and α-ball radius, for
display and export).
"""
