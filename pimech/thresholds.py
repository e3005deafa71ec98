"""Every number that changes a result, in one place (cf. ``trimesh.tol``).

Relative thresholds are dimensionless; "of the diameter" thresholds are
multiplied by the model's diameter before use, so a model in millimetres and
the same model in metres take the same decisions. The analysis options a
user sets (the symmetry tolerance, the detail area, ...) are *not* here: they
are :class:`pimech.options.AnalysisOptions`.

:data:`ALGORITHM_VERSION` includes a digest of these values, so changing any
of them changes every object id and no cache serves a stale report.
"""

from __future__ import annotations

import hashlib
from dataclasses import astuple, dataclass


@dataclass(frozen=True)
class Thresholds:
    """Thresholds for validation, frame selection and symmetry decisions."""

    # ------------------------------------------------------------- validation
    #: A rotation is accepted when ``|R Rᵀ - I|_max`` is below this.
    #: BOP files store 8-9 significant digits, hence not 1e-12.
    orthonormal: float = 1e-5
    #: A face whose area is below ``zero_area * extent**2`` is dropped.
    zero_area: float = 1e-14
    #: Points are coplanar / collinear when the smallest / middle singular
    #: value of the centred coordinates is below this times the largest.
    flatness: float = 1e-9
    #: Coordinates beyond this magnitude (model units) are refused: float64
    #: keeps ~16 digits, so larger models lose the detail the frame needs.
    max_coordinate: float = 1e12
    #: Vertices closer than this times the model's extent are one vertex.
    #: float32 files resolve ~6e-8 of their extent, so distinct vertices of
    #: a stored model never merge, while the corners an STL repeats do.
    weld: float = 1e-9

    # ------------------------------------------------------------------ frame
    #: Two principal moments count as equal when their gap, relative to the
    #: largest moment, is below this. A symmetric model read from a float32
    #: file (STL, GLB, most PLY) has its equal moments split by up to ~1e-5;
    #: below 1e-3 the eigenvectors are too sensitive to mean anything, and
    #: the in-plane axes are chosen from the geometry instead.
    eigen_gap: float = 1e-3
    #: Entries of two frame signatures that differ by less than this (they are
    #: normalised to order one) are treated as equal and the next entry
    #: decides. Well above round-off (1e-13), well below any real difference.
    signature: float = 1e-8
    #: ... but where a model's colour enters the signature, its shape's entries tie within this
    #: (a float32 file's round-off, ~1e-7): candidates the shape cannot tell apart are chosen by
    #: their colour, not by the round-off of a moved copy's coordinates.
    colour_tie: float = 1e-5
    #: Angular harmonics of the in-plane mass profile (resolves 24-fold and more).
    harmonics: int = 36
    #: Concentration of the von Mises kernel of the spherical mass profile.
    sphere_kappa: float = 12.0
    #: Points kept (by a fixed stride, which moves with the model) for the
    #: profiles, and for the third and fourth moments.
    profile_points: int = 8_000
    moment_points: int = 200_000
    #: Peaks of a mass profile within this (relative to its scale) of the
    #: highest are tied: candidate frames related by a symmetry of the shape.
    peak_tie: float = 1e-6
    #: Meshes with more faces use one quadrature point per face instead of six.
    fine_rule_max_faces: int = 20_000

    # --------------------------------------------------------------- symmetry
    #: Surface samples per deviation measure (coarse screen, refinement, decision).
    coarse_samples: int = 160
    #: Of those, the first ones measured at every angle of the report's profile.
    profile_samples: int = 64
    refine_samples: int = 1_000
    fine_samples: int = 4_000
    #: Surface samples indexed (KD-tree) for the coarse screen of a mesh.
    indexed_samples: int = 20_000
    #: Clouds larger than this are indexed through a fixed-stride subset.
    max_indexed_points: int = 100_000
    sampling_seed: int = 20240611
    #: The coarse screen keeps a candidate whose statistics are within this
    #: factor of the limits (its axis is not refined yet).
    coarse_slack: float = 1.6
    #: ... and the second screen, on the refinement sampling, within this.
    screen_slack: float = 1.1
    #: Largest eigen-gap for which a shape is also searched as if isotropic.
    near_isotropic: float = 0.05
    #: Below this smallest eigen-gap the principal axes are too loosely fixed
    #: to carry a group's 2-fold axes: other candidates are searched as well.
    loose_axes_gap: float = 0.1
    #: An axis within this of an axial frame's unique axis is that axis.
    unique_axis_deg: float = 30.0
    #: Two group elements are one when no matrix entry differs by this:
    #: distinct elements of any group up to 60 elements (or D_n, n ≤ 60) differ
    #: by at least 2 sin(3°) ≈ 0.1 somewhere, estimated axes by ~1e-3.
    group_atol: float = 0.05

    # ------------------------------------------------- symmetry: decision rule
    #: At most this fraction of the surface beyond ``exact_distance`` times
    #: the tolerance: an exact match (see ``symmetry.rule``); for a cloud,
    #: plus ``noise_allowance`` times the share its own noise puts there.
    exact_area: float = 0.005
    exact_distance: float = 0.25
    noise_allowance: float = 1.5
    #: The mean distance limit, as a fraction of the tolerance.
    mean_ratio: float = 0.5
    #: Details are at most this many tolerances deep (at the
    #: ``depth_quantile``; 13 % of the diameter by default): annotated details
    #: of real parts reach 8 %, a watering can's spout or a mug's wide handle 13–22 %.
    depth_ratio: float = 6.5
    #: Generic angles deciding a continuous symmetry (none within 2° of a
    #: k·360°/N for N ≤ 24), and the ones its axis is refined on.
    generic_angles_deg: tuple[float, ...] = (23.0, 67.0, 131.0, 173.0, 229.0, 307.0)
    refine_angles_deg: tuple[float, ...] = (67.0, 173.0, 229.0)
    #: Folds refined on their own while screening; the others share the
    #: continuous hypothesis's line (an N ≥ 3-fold axis is a principal axis,
    #: which that refinement finds as well; a 2-fold axis need not be).
    own_line_folds: tuple[int, ...] = (2,)
    #: Flip directions screened per π/N about a dihedral main axis.
    flip_samples: int = 36

    # ------------------------------------------- symmetry: judgement calls
    #: A symmetry that holds only up to details is *firm* (no person need
    #: look) when the details are small on every count; otherwise it is a
    #: judgement call, reported for review, and the conservative group is
    #: kept. Measured with exact distances on 12 annotated-symmetric T-LESS
    #: and ITODD parts and a labelled corpus of 16 synthetic kinds (meshes,
    #: 0.3 %-noise clouds, scan-like meshes, moved at random): the details
    #: annotators ignore (holes, notches, lettering, grooves, threads, seams;
    #: the T-LESS parts whose details are small) leave ≤ 4.2 % of the surface
    #: beyond the tolerance, ≤ 5.9 % of the diameter deep at the 99th
    #: percentile and ≤ 0.22 % of the diameter of mean deviation above the
    #: median; the features they do not ignore (handles, spouts, off-axis
    #: caps, grips, end plates, unequal sides, scissor grips) go beyond at
    #: least one of these: 2.3–14 % of the surface, 7.7–22 % of the diameter
    #: deep, a whole surface off by more than noise (a box with sides 6 %
    #: apart), or — a screw's head flipped onto its tip — all three at once
    #: just below the first two and 0.24 % above the median. No limits
    #: separate the two sets with room to spare: where they meet the rule
    #: errs towards a flag (a screw is worse silently wrong than flagged, a
    #: T-LESS part with 0.22 % is flagged). With the default options (2 %,
    #: 15 %) the limits are 5 % of the surface, 6.5 % and 0.2 % of the
    #: diameter; they scale with the options, so that one knob moves all.
    #: ``python -m benchmarks.real_models`` cross-validates them by kind.
    firm_area_ratio: float = 1 / 3  # of the detail area
    firm_depth_ratio: float = 3.25  # tolerances
    firm_excess_ratio: float = 0.1  # tolerances
    #: Where the details are (:mod:`pimech.symmetry.evidence`): a continuous
    #: symmetry that holds up to details is firm when they go all around its
    #: axis — balanced within ``around_balance`` (annotated details: ≤ 0.10,
    #: features: ≥ 0.71), with no one-sided region holding more than
    #: ``region_share`` of them (a handle and a spout on opposite sides
    #: balance at 0.19–0.30, each half of the area). Deviating samples
    #: within ``region_link`` sample spacings are one region.
    around_balance: float = 0.35
    region_share: float = 0.4
    region_link: float = 2.5
    #: ... or when they are cut into the body: at most this share of the
    #: deviating samples' copies stand out of the solid (features: ≥ 0.71).
    recess_share: float = 0.3
    #: A continuous test whose statistics miss the limits by no more than
    #: this factor is located too: details all around that make it miss are
    #: a silent under-claim otherwise, flagged with the larger group offered.
    under_claim_slack: float = 2.0
    #: A mesh's noise floor is the smallest median deviation among the other
    #: rotations that hold (a scan's exact symmetries are not exact), at
    #: most this many tolerances: a whole surface off by more is no noise.
    noise_floor_ratio: float = 0.25
    #: How far a coarse screen relaxes the firm limits (see ``Rule.accepts``).
    firm_slack: float = 1.6
    #: The percentile of the deviations that measures a detail's depth.
    depth_quantile: float = 0.99
    #: A decision rejected with a margin above ``-close_margin`` is a close
    #: call too: the group it would add is offered for review.
    close_margin: float = 0.1
    #: A smaller group that fits exactly wins over a larger one that fits up
    #: to details (a rim's five spokes) only when the larger group's mean
    #: deviation is clearly worse: above ``subgroup_ratio`` times the
    #: subgroup's and by more than ``subgroup_gap`` of the tolerance (so that
    #: two round-off-sized means are not told apart). Scan
    #: noise can make one fold of a can "exact" by chance; it cannot make
    #: the continuous test twice as bad.
    subgroup_ratio: float = 2.0
    subgroup_gap: float = 0.02

    # ------------------------------------------------------ symmetry: colour
    #: The appearance convention (:mod:`pimech.symmetry.colour`): a moved
    #: sample whose colour differs from the surface colour where it lands by
    #: this ΔE counts as off by the distance tolerance. CALIBRATION PENDING.
    colour_tolerance: float = 10.0
    #: ... or by this many times the model's own colour noise, where larger.
    colour_noise_ratio: float = 3.0
    #: A colour deviation counts at most this many tolerances (twice a
    #: detail's depth limit: as far as the worst real non-symmetries deviate).
    colour_cap: float = 13.0
    #: ``k_L`` of the colour difference: lightness differences count half
    #: (CMC's and CIE94's l:c = 2:1), as shading and exposure move them most.
    colour_lightness_weight: float = 2.0
    #: ... and the same surface lit up to this much brighter or darker (linear light) is the same
    #: colour: the shading a scan bakes into its texture, which the object does not carry. A red
    #: scan shaded by a light from one side (0.6-1.0 of its albedo) loses its symmetry without it
    #: (a clamp's C2, a block's D4), keeps it at 1.25; the printed models' faces differ far more.
    colour_shading: float = 1.25
    #: A copy lands on its colour when the surface carries it where the copy lands or within this
    #: many tolerances of that point (1 % of the diameter by default, half the distance a copy may
    #: be off the surface): a colour boundary moved by less is no more visible than a surface moved
    #: by less than the tolerance, and a geometric refinement leaves an axis that a colour pattern
    #: alone fixes (a stripe on a faceted cylinder) off by that much. Read off the nearest of the
    #: indexed samples (``colour_neighbours`` of them).
    colour_reach: float = 1.0
    colour_neighbours: int = 8

    # ---------------------------------------------- symmetry: axis refinement
    #: Gauss-Newton iterations of a quick (screening) and a full refinement.
    quick_iterations: int = 4
    full_iterations: int = 12
    #: The last iterations of a full refinement use exact closest points.
    exact_iterations: int = 5
    #: Largest step per iteration: direction (radians), position (diameters).
    max_turn: float = 0.08
    max_shift: float = 0.05
    #: The robust scale: starts at ``scale_start`` diameters, shrinks by
    #: ``anneal`` per iteration (the first steps see every sample: the broad
    #: basin), never below ``scale_floor`` diameters (tessellation).
    scale_start: float = 0.05
    anneal: float = 0.6
    scale_floor: float = 0.002
    #: A refined axis this close to a principal axis through the centroid
    #: (radians, diameters) *is* it: the float64 eigenvector is more precise
    #: than a float32 raycast refinement.
    snap_angle: float = 2e-4
    snap_offset: float = 2e-5

    # ---------------------------------------------- symmetry: axis hypotheses
    #: Pairs of moments closer than this (relative to the largest) span a
    #: plane that is searched for 2-fold axes, every ``plane_step_deg``.
    plane_gap: float = 0.1
    plane_step_deg: float = 10.0
    #: Face-normal clusters considered, the smallest share of the area one
    #: must hold, and the area ratio above which two may be swapped by a 2-fold axis.
    normal_clusters: int = 5
    min_cluster_share: float = 0.03
    swap_ratio: float = 0.7
    #: Candidate directions this close (degrees, either sense) are one.
    same_direction_deg: float = 3.0
    #: Refined axes this close (degrees, and diameters apart) are one axis;
    #: 2-fold axes this close to a right angle (degrees) form a D2.
    same_axis_deg: float = 3.0
    same_axis_offset: float = 0.02
    perpendicular_deg: float = 5.0

    # ------------------------------------------------ symmetry: given by people
    #: A given rotation may be off orthonormal by this (annotations are rounded).
    given_orthonormal: float = 1e-3
    #: The given transforms must share a fixed point within this many diameters.
    given_fixed_point: float = 0.01
    #: Products of given rotations are one element within this (matrix
    #: entries): files keep 6-9 digits, so 1 rad does not pass for 360°/N.
    given_closure_atol: float = 1e-4
    #: Largest group a given set may generate.
    given_max_order: int = 240
    #: Every given axis (a transform's, a continuous one) must pass within this
    #: many diameters of the centroid: a symmetry of the model goes through it
    #: (its fixed point is the centroid), so an axis far away is a wrong unit
    #: or frame, and numbers near the float range would overflow the frame.
    given_max_offset: float = 1.0

    # ------------------------------------------------------ sizes and metrics
    #: Hulls of up to this many vertices are searched exhaustively for the
    #: diameter; up to ``hull_max_points`` points go through qhull first.
    exact_pairs: int = 3000
    hull_max_points: int = 20_000
    #: Continuous-symmetry metrics: the grid that brackets the minimum over the
    #: angle (degrees), then golden-section iterations: 0.618^46 of the 10° bracket is 6e-11 rad.
    bracket_deg: float = 5.0
    golden_iterations: int = 46
    #: Rounds of cutting planes (a point added per pose and round) before a pose's search
    #: runs over all its points: the largest error of a turn sits at a few points.
    cutting_rounds: int = 16

    # ---------------------------------------------------------------- labels
    #: Scores within this of the maximum count as tied (lowest index wins).
    tie: float = 1e-9

    def digest(self) -> str:
        """8 hex digits that change whenever any value here changes."""
        return hashlib.sha256(repr(astuple(self)).encode()).hexdigest()[:8]


thresholds = Thresholds()

#: Bump the number when a change of code alters any number in a report; the
#: digest follows the thresholds by itself.
ALGORITHM_VERSION = f"pimech-3.{thresholds.digest()}"
