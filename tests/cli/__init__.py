"""Tests of jaxrisk.cli."""
