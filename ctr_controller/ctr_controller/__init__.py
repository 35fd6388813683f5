"""Indirect hybrid force/position control of the concentric-tube robot."""
