"""turbagg.bench."""
