"""turbagg.particles.contact: contact sub-models, one module per axis, and their composition.

Tables (config keyword -> :class:`.model.Model`, the point function and its declarations):
normal.NORMAL, damping.DAMPING, sliding.SLIDING, rolling.ROLLING, twisting.TWISTING;
compose.FAMILIES maps the axis names to them.
"""
