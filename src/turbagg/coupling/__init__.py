"""turbagg.coupling: fluid-particle coupling primitives (plain array functions).

stencil          tensor-product grid stencils (base node, 1-D weights), shared below
interpolation    grid fields -> particle centres (``trilinear``, ``lagrange4``); u, omega, D, S
spreading        particle point forces -> grid body-force density (``roma``, ``uniform``)
forces           drag (Di Felice), viscous torque, Saffman and Magnus lift; tau_p
volume_fraction  local particle volume fraction phi for the drag crowding factor
momentum         two-way reaction over a fluid step with exact momentum exchange
kernels          numba gather/scatter kernels;  reference: NumPy twins of every kernel
"""
