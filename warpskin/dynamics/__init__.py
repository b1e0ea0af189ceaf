"""Dynamics: rigid bodies, joints, FEM, muscles, attachments and the implicit solver."""
