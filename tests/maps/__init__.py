"""Tests of jaxrisk.maps."""
