"""Airway acoustics: area functions from meshes and a source-filter speech synthesizer."""
