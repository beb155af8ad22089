"""turbagg.coupling."""
