"""Tests of jaxrisk.world."""
