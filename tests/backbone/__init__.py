"""Tests of jaxrisk.backbone."""
