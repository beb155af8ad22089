"""Published numbers of the paper this code starts from: Dizaji & Marshall, "On the
significance of two-way coupling in simulation of turbulent particle agglomeration", Table 1
(the forced turbulence, dimensionless). The one place they are written; the Table 2 cases are
the presets ``case1`` … ``case12`` (:mod:`turbagg.config`).
"""
from __future__ import annotations

__all__ = ["TABLE1", "TABLE1_NU", "table1_re_lambda"]

#: Table 1, turbulence parameters: q, ε, ℓ0, λ, η, u0, T_ℓ.
TABLE1 = {"q": 0.122, "epsilon": 0.015, "u0": 0.285, "l0": 0.771, "lambda": 0.285, "eta": 0.016, "t_l": 2.71}
#: Table 1, kinematic viscosity ν.
TABLE1_NU = 0.001


def table1_re_lambda() -> dict[str, float]:
    """The two Taylor Reynolds numbers of Table 1's values (physics.md §1): u0 λ/ν = 81 and
    q^½ λ/ν = 99, the value the paper quotes."""
    lam, nu = TABLE1["lambda"], TABLE1_NU
    return {"re_lambda": TABLE1["u0"] * lam / nu, "re_lambda_q": TABLE1["q"] ** 0.5 * lam / nu}
