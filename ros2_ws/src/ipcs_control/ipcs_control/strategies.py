"""Compensation strategies, selectable by name (Table VI and two more).

The seven Table VI rows vary the compensation around the H-infinity law; they all keep the
hybrid supervisor (swing-up, feedback linearization outside 3 deg), because Table VI compares
steady-state errors while balancing, which is the H-infinity region in every row, and a run
that starts from the rest on the stop must be swung up first. Two more names:
  * "hybrid": the paper's full suite, swing-up + FL + H-inf + DOB + Tustin. It is the same
    configuration as the row "hinf_dob_tustin" ("this study"), under its own name;
  * "hinf_only": the H-infinity law alone, everywhere up to the fault angle, no swing-up and no
    FL, with full compensation (DOB + Tustin): the paper's "only the H-inf control is active"
    case of the maximum-operation-angle test, where the compensation is not what is compared.
"""

from __future__ import annotations

from dataclasses import dataclass

from .friction_compensation import TustinTerms


@dataclass(frozen=True)
class Strategy:
    """One compensation strategy: which laws and compensations are on.

    Attributes
    ----------
    name : str
        The strategy's name (a key of `STRATEGIES`).
    hybrid : bool
        Swing-up and feedback linearization outside the H-inf region.
    dob : bool
        Disturbance observer on.
    tustin : TustinTerms or None
        Tustin terms compensated; None for no Tustin compensation.
    """

    name: str
    hybrid: bool          # swing-up and feedback linearization outside the H-inf region
    dob: bool
    tustin: TustinTerms | None   # None: no Tustin compensation

    @property
    def description(self) -> str:
        """A short human-readable summary, e.g. "hybrid + DOB + Tustin"."""
        parts = ["hybrid" if self.hybrid else "H-inf only"]
        if self.dob:
            parts.append("DOB")
        if self.tustin is not None:
            dropped = [n for n in ("coulomb", "stribeck", "viscous") if not getattr(self.tustin, n)]
            parts.append("Tustin" + (f" without {', '.join(dropped)}" if dropped else ""))
        return " + ".join(parts)


_FULL = TustinTerms()

STRATEGIES: dict[str, Strategy] = {s.name: s for s in (
    Strategy("hinf", True, False, None),
    Strategy("hinf_dob", True, True, None),
    Strategy("hinf_tustin", True, False, _FULL),
    Strategy("hinf_dob_tustin", True, True, _FULL),
    Strategy("hinf_tustin_no_coulomb", True, False, TustinTerms(coulomb=False)),
    Strategy("hinf_tustin_no_viscous", True, False, TustinTerms(viscous=False)),
    Strategy("hinf_tustin_no_stribeck", True, False, TustinTerms(stribeck=False)),
    Strategy("hinf_only", False, True, _FULL),
    Strategy("hybrid", True, True, _FULL),
)}

TABLE_VI = ("hinf_dob_tustin", "hinf", "hinf_dob", "hinf_tustin", "hinf_tustin_no_coulomb",
            "hinf_tustin_no_viscous", "hinf_tustin_no_stribeck")


def get_strategy(name: str) -> Strategy:
    """The strategy of this name.

    Parameters
    ----------
    name : str
        A key of `STRATEGIES`.

    Returns
    -------
    Strategy
        The strategy.

    Raises
    ------
    ValueError
        On an unknown name (the message lists the known ones).
    """
    try:
        return STRATEGIES[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown strategy {name!r} (expected one of {', '.join(STRATEGIES)})") from None
