"""Offline FE module (seed ch. 5-7)."""
