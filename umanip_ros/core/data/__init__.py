"""Demonstration data: the bag schema, datasets, reading, writing and replaying bags (layer 1)."""
