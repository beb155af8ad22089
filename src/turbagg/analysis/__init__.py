"""turbagg.analysis."""
