"""Tests of jaxrisk.evaluate."""
