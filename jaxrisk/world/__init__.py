"""The synthetic world: ``sim`` (a tabletop with a known hazard ground truth, its hazard
table from the graded prior), ``demonstrator`` (its pick → place recordings) with
``own_table`` (the demonstrator's own hazard table), and ``demo`` with ``demo_plan`` (the
main job)."""
