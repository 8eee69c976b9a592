"""Tests of jaxrisk.train."""
