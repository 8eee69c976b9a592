"""Tests of jaxrisk.storage."""
