"""Mechanics of a planar concentric-tube robot: tube description, rod BVP, robot and contact."""
