"""The parameters of a study in the paper's units (:class:`Parameters`), validated at construction."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar, Dict, Optional

from fegran.base.errors import ParameterError, require_delta, require_positive
from fegran.constitutive.relations import A_GROSSMAN, CRSet, get_crs
from fegran.strip.shooting import check_f

#: the CR sets by name (``--crs``)
CRS_NAMES = ("grossman", "jr")

#: above it f_max(L) < 1e-8, the smallest f accepted: no admissible f (and f_max is slow)
L_MAX = 1e18


@dataclass(frozen=True)
class Parameters:
    """One point of the study: the paper's ``L``, the area fraction ``f``, the aspect ratio ``delta``, the CR set.

    ``L`` is always the paper's coefficient (5), whatever the CR set: with
    ``crs="jr"`` the Jenkins-Richman coefficient of the same physical box is
    :attr:`L_crs` (``0.44375 L``), which the subpackage classes take.  The
    parameters are checked here, before anything is computed; a bad one
    raises :class:`~fegran.base.errors.ParameterError` naming it and its
    allowed range, in the words of the ``fegran`` command (``--L``, ``--f``,
    ``--delta``, ``--crs``, ``--a``).

    Parameters
    ----------
    L
        the paper's coefficient ``L`` (default 1.25e4), in (0, 1e18].
    f
        area fraction, in (0, f_max(L)); ``None`` for the steps that scan f
        (:func:`~fegran.api.stability_curve`, :func:`~fegran.api.wnl_curve`).
    delta
        aspect ratio ``L_y/L_x`` of the box, in [1e-3, 1e3]; ``None`` for the 1D steps.
    crs
        ``"grossman"`` (default) or ``"jr"``.
    a
        Grossman's free-volume constant, in [0, 1) (default ``1 - sqrt(3/8)``); unset with ``crs="jr"``.
    """

    L: float = 12500.0
    f: Optional[float] = None
    delta: Optional[float] = None
    crs: str = "grossman"
    a: Optional[float] = None

    #: TeX labels of the parameters, for figures
    labels: ClassVar[Dict[str, str]] = {"L": r"$\mathcal{L}$", "f": "$f$", "delta": r"$\Delta$"}

    def __post_init__(self):
        if self.crs not in CRS_NAMES:
            raise ParameterError("crs", self.crs, " or ".join(CRS_NAMES))
        if self.crs != "grossman" and self.a is not None:
            raise ParameterError("a", self.a, "unset with --crs jr (a is the Grossman free-volume constant)")
        a = A_GROSSMAN if self.a is None else self.a
        if not (0.0 <= a < 1.0):
            raise ParameterError("a", a, "in [0, 1)")
        L = require_positive("L", self.L)
        if L > L_MAX:
            raise ParameterError("L", L, "in (0, 1e18] (above it no area fraction f is admissible)")
        object.__setattr__(self, "L", L)
        if self.f is not None:
            object.__setattr__(self, "f", check_f(self.L_crs, self.f, self.relations))
        if self.delta is not None:
            object.__setattr__(self, "delta", require_delta("delta", require_positive("delta", self.delta)))

    @property
    def relations(self) -> CRSet:
        """The CR set (:class:`fegran.constitutive.relations.CRSet`)."""
        return get_crs(self.crs, A_GROSSMAN if self.a is None else float(self.a))

    @property
    def L_crs(self) -> float:
        """The CR set's own coefficient of the paper's ``L`` (``relations.convert_L(L)``): what the subpackages take."""
        return self.relations.convert_L(self.L)

    def replace(self, **changes) -> "Parameters":
        """A copy with some parameters changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        return {"L": self.L, "f": self.f, "delta": self.delta, "crs": self.crs, "a": self.a}

    # -- what a step needs --------------------------------------------------
    def need_f(self) -> float:
        if self.f is None:
            raise ParameterError("f", None, "given for this step (the area fraction, in (0, f_max(L)))")
        return self.f

    def need_delta(self, name: str = "delta") -> float:
        if self.delta is None:
            raise ParameterError(name, None, "given for this step (the aspect ratio L_y/L_x of the box)")
        return self.delta
