"""Pseudo-rigid-body model, Cartesian stiffness and intrinsic force estimation."""
