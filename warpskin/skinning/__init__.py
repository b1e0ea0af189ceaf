"""Skinning API: skin meshes driven by rigid frames, FEM nodes and elements."""
