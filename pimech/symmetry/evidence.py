"""Where a moved copy deviates, not only how much.

The statistics of :mod:`pimech.symmetry.rule` (area beyond the tolerance,
mean, depth, spread) say how much a rotated copy misses the surface; they
cannot tell a handle from a ring of holes, which deviate alike. Where they
deviate can: the surface samples whose moved copy lands beyond the
tolerance are grouped into connected **regions**, and their **balance**
about the tested axis says whether they sit on one side of it or all around
it::

    balance = |Σ r_i e^{iφ_i}| / Σ r_i

over the deviating samples, with ``(r_i, φ_i)`` their polar coordinates
about the axis: 0 when the deviations go all around (a bolt circle of holes,
slots on every side, lettering around a can), 1 when they sit in one sector
(a mug's handle, a spout, a grip, a cap off the axis).

Measured with the fine sampling of ``python -m benchmarks.real_models`` on
the labelled corpus and the real development models, about a continuous
axis that passes up to details: the details that annotators ignore (T-LESS
connectors, turned parts with holes, notches and slots) balance at 0.06–0.10,
every feature they do not ignore at 0.71–0.94. A pair of features on
opposite sides (a watering can's handle and spout) balances at 0.19–0.30
overall, but each of them is a region that holds half of the deviating area
on its own side: so the deviations count as *all around* only when they
balance within :attr:`~pimech.thresholds.Thresholds.around_balance` and no
region holding more than :attr:`~pimech.thresholds.Thresholds.region_share`
of them is one-sided itself. Half-turns are not judged this way: a flip
moves a plate at one end of a part onto the other end, which deviates at
both ends and balances like a detail.

**Cut in or standing out.** On a surface that bounds a solid, each deviating
sample's moved copy lands either outside the solid (the copy of a handle in
the air) or inside it (the copy of a hole's wall in the material). About a
continuous axis the features annotators do not ignore stand out (71–99 % of
the deviating samples outside: handles, caps, grips, a screw's head), while
a turned part's slots and notches are cut in (T-LESS obj_15: 2 %): at most
:attr:`~pimech.thresholds.Thresholds.recess_share` outside is *cut in*.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from ..thresholds import thresholds


@dataclass(frozen=True)
class Evidence:
    """Where one rotation's copy deviates beyond the tolerance.

    Attributes
    ----------
    regions : int
        Connected regions of the deviating surface (samples within
        ``thresholds.region_link`` sample spacings are connected).
    largest_share : float
        The largest region's share of the deviating samples.
    largest_extent : float
        The largest region's extent (its bounding-box diagonal), ÷ the diameter.
    balance : float
        How one-sided the deviations are about the axis (module text): 0 all around, 1 one sector.
    largest_balance : float
        The same for the largest region alone.
    protrusion : float or None
        The share of the deviating samples whose moved copy lands outside the
        solid (what stands out of the body: a handle, a cap) rather than
        inside it (what is cut into it: a hole, a slot, a groove); ``None``
        where the surface bounds no solid (a cloud, an open shell).
    """

    regions: int
    largest_share: float
    largest_extent: float
    balance: float
    largest_balance: float
    protrusion: float | None = None

    def all_around(self) -> bool:
        """Do the deviations go all around the axis, with no one-sided region dominating?"""
        t = thresholds
        return self.balance <= t.around_balance and (self.largest_share <= t.region_share
                                                     or self.largest_balance <= t.around_balance)

    def cut_in(self) -> bool:
        """Are the deviations cut into the body (holes, slots, notches), not standing out of it?"""
        return self.protrusion is not None and self.protrusion <= thresholds.recess_share

    def detail_like(self) -> bool:
        """Where the deviations are says they are details: all around the axis, or cut into the body."""
        return self.all_around() or self.cut_in()

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Evidence:
        protrusion = d.get("protrusion")
        return cls(int(d["regions"]), float(d["largest_share"]), float(d["largest_extent"]), float(d["balance"]),
                   float(d["largest_balance"]), None if protrusion is None else float(protrusion))


#: No sample deviates: nothing to locate.
NOTHING = Evidence(0, 0.0, 0.0, 0.0, 0.0)
