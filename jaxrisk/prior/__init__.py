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

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time names load on first use
    from jaxrisk.prior.attributes import SUPPORT as SUPPORT
    from jaxrisk.prior.attributes import load_attributes as load_attributes
    from jaxrisk.prior.build import build_prior as build_prior
    from jaxrisk.prior.build import write_prior as write_prior
    from jaxrisk.prior.calibration import calibrate_prior as calibrate_prior
    from jaxrisk.prior.edits import edit_bundle as edit_bundle
    from jaxrisk.prior.edits import read_edits as read_edits
    from jaxrisk.prior.edits import read_rules as read_rules
    from jaxrisk.prior.grades import graded_risk_lut as graded_risk_lut
    from jaxrisk.prior.grades import load_grades as load_grades
    from jaxrisk.prior.llm import ChatEndpoint as ChatEndpoint
    from jaxrisk.prior.ratings import read_ratings as read_ratings
    from jaxrisk.prior.ratings import risk_lut_from_csv as risk_lut_from_csv
    from jaxrisk.prior.rules import PriorEdit as PriorEdit
    from jaxrisk.prior.rules import PriorRule as PriorRule
    from jaxrisk.prior.rules import apply_rules as apply_rules

_API = {
    "jaxrisk.prior.ratings": ("read_ratings", "risk_lut_from_csv"),
    "jaxrisk.prior.grades": ("graded_risk_lut", "load_grades"),
    "jaxrisk.prior.attributes": ("SUPPORT", "load_attributes"),
    "jaxrisk.prior.build": ("build_prior", "write_prior"),
    "jaxrisk.prior.llm": ("ChatEndpoint",),
    "jaxrisk.prior.rules": ("PriorEdit", "PriorRule", "apply_rules"),
    "jaxrisk.prior.edits": ("edit_bundle", "read_edits", "read_rules"),
    "jaxrisk.prior.calibration": ("calibrate_prior",),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)
