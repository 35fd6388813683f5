"""Bring-up of the ctr graph: per-node parameter files, the launcher (parameters, processes,
supervision, evaluation), the in-process graph and the graph benchmark."""
