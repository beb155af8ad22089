"""turbagg.fluid."""
