"""turbagg.coupling: fluid-particle coupling — the primitives (plain array functions) and the
multiple-time-step stepper that joins the fluid solver and the DEM (the only package that
imports both ``fluid`` and ``particles``).

stepper          CoupledStepper: one fluid step of the coupled system (paper §2.1, §3; physics.md §3)
mts              numba kernels of the stepper: sub-step selection, look-ahead check, u/omega fields
stencil          tensor-product grid stencils (base node, 1-D weights), shared below
interpolation    grid fields -> particle centres (``trilinear``, ``lagrange4``); u, omega, D, S
spreading        particle point forces -> grid body-force density (``roma``, ``uniform``)
forces           drag (Di Felice), viscous torque, Saffman and Magnus lift; tau_p
volume_fraction  local particle volume fraction phi for the drag crowding factor
momentum         two-way reaction over a fluid step with exact momentum exchange
kernels          numba gather/scatter kernels;  reference: NumPy twins of every kernel
"""
