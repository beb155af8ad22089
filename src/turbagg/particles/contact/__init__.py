"""turbagg.particles.contact."""
