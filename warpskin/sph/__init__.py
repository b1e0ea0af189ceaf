"""SPH liquid with moving, deforming triangle-mesh boundaries."""
