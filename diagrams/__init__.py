"""Builders that compose the grinding systems into Drake diagrams."""
