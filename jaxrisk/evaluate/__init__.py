"""Evaluation of a bundle against the demonstrator: the paper's two protocols.

- :func:`~jaxrisk.evaluate.value_protocol.value_protocol` (Table 1) and its ablations;
- :func:`~jaxrisk.evaluate.trajectory_protocol.trajectory_protocol` (Table 2);
- :func:`~jaxrisk.evaluate.run.evaluate_bundle`: both, written as one output set
  (``jaxrisk evaluate``).
"""
