"""Tests of jaxrisk.plan."""
