"""Teleoperation: the space mouse, command shaping, recording, the scripted teacher (layer 3)."""
