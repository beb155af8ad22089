"""turbagg.plots."""
