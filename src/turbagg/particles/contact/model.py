"""One entry of a contact-model table (design rule 2): the point function and what it declares.

Each axis module (:mod:`.normal`, :mod:`.damping`, :mod:`.sliding`, :mod:`.rolling`,
:mod:`.twisting`) holds a table ``{config keyword: Model}`` and the history slots its axis owns
(``HISTORY``). The composed law's history row, the config's choices and the rules on which
combinations are allowed (:func:`turbagg.particles.contact.compose.combination_problems`) are all
generated from these declarations.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

__all__ = ["Model"]


@dataclass(frozen=True)
class Model:
    """A contact sub-model.

    fn : the numba point function (signature in its axis module's docstring).
    params : fields of the parameter record it reads (``compose.PARAM_FIELDS``).
    force : a normal model that gives a force (False only for ``normal = "none"``).
    adhesive : a normal model with adhesion: it needs a surface energy γ > 0, and a normal
        model with a force but without adhesion refuses γ > 0.
    needs_adhesion : needs an adhesive normal model; ``reason`` says why.
    needs_force : needs a normal model that gives a force (the tangential resistances).
    """

    fn: Callable
    params: tuple[str, ...] = ()
    force: bool = True
    adhesive: bool = False
    needs_adhesion: bool = False
    needs_force: bool = False
    reason: str = ""
