"""turbagg.particles."""
