"""Small 3-vector helpers on tuples for the numba point functions.

Vectors are plain ``(x, y, z)`` float tuples so the contact point functions allocate nothing in
the hot loop. Each helper has the obvious NumPy equivalent, used by :mod:`..reference`.
"""
import math

import numba

# LLVM fast-math subset for the contact point functions: fused multiply-add (contract),
# x / y as x * (1 / y) (arcp) and no signed zeros (nsz). No reassociation and no NaN/inf
# assumptions: the results stay deterministic and independent of the thread count; they differ
# from strict IEEE evaluation (and from the NumPy reference) in the last bits only.
FASTMATH = {"contract", "arcp", "nsz"}


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=FASTMATH)
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=FASTMATH)
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=FASTMATH)
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=FASTMATH)
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=FASTMATH)
def scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=FASTMATH)
def norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=FASTMATH)
def to_tangent_plane(xi, n):
    """Project a stored tangential history vector onto the plane normal to ``n``, keeping |xi|.

    The contact normal rotates between sub-steps; the spring must stay tangent without changing its
    stored elastic displacement (objectivity, Marshall 2009 sec. 3). A vector parallel to ``n`` has
    no tangent direction left and is dropped. The rescaling factor |xi| / |p| is taken as
    (|xi|^2 / |p|^2)^(1/2): one square root instead of two (a hot path of the pair loop).
    """
    mag2 = dot(xi, xi)
    if mag2 == 0.0:
        return (0.0, 0.0, 0.0)
    xn = dot(xi, n)
    p = (xi[0] - xn * n[0], xi[1] - xn * n[1], xi[2] - xn * n[2])
    pm2 = dot(p, p)
    if pm2 == 0.0:
        return (0.0, 0.0, 0.0)
    return scale(math.sqrt(mag2 / pm2), p)
