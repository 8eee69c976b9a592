"""The synthetic world and the offline prior: ``sim`` (a tabletop with a known hazard
ground truth), ``demonstrator`` (its pick → place recordings), ``hazards`` (the rule-based
risk LUT), ``demo`` (the main job) and ``shipped`` (categories, data files, default bundle)."""
