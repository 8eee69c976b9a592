"""The synthetic world and the offline prior: ``sim`` (a tabletop with a known hazard
ground truth), ``demonstrator`` (its pick → place recordings) with ``own_table`` (the
demonstrator's own hazard table), ``grades`` and ``hazards`` (the graded, rule-based risk
LUTs), ``rule_files`` (prior rule files) and ``demo`` with ``demo_plan`` (the main job)."""
