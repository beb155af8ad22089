"""turbagg.io."""
