"""Perception: from an observation to a belief — visible-object estimates, target visibility,
the occupancy distributions and their history."""
