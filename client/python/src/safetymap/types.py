"""The typed results and inputs of safetymap.Client: dataclasses with numpy arrays, converted
from and to the generated messages (safetymap.v1.safetymap_pb2). Units are in the field names
(_m, _kg, _mps, _radps, _kgm2), as in the proto; directions are in base axes, points in tip
axes."""
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from safetymap.v1 import safetymap_pb2 as pb

CONTACT_TYPES = {"transient": pb.CONTACT_TYPE_TRANSIENT,
                 "quasi_static": pb.CONTACT_TYPE_QUASI_STATIC}


def _enum_name(enum, value, prefix):
    """VELOCITY_STATUS_OPTIMAL -> "optimal"; UNSPECIFIED -> ""."""
    name = enum.Name(value)[len(prefix):].lower()
    return "" if name == "unspecified" else name


def _vec3(v):
    return np.array([v.x, v.y, v.z])


def vec3_pb(values, name):
    a = np.asarray(values, dtype=float).reshape(-1)
    if a.shape != (3,):
        raise ValueError(f"{name}: {values!r} must have 3 components")
    return pb.Vec3(x=a[0], y=a[1], z=a[2])


def contact_type_pb(contact):
    try:
        return CONTACT_TYPES[contact]
    except KeyError:
        raise ValueError(f"contact: {contact!r} must be one of {sorted(CONTACT_TYPES)}") from None


# ---------------------------------------------------------------------------------------------
# Inputs


@dataclass(frozen=True)
class Contact:
    """The Table A.2 body location a point may strike and the contact area."""
    location: str
    area_cm2: float

    def to_pb(self):
        return pb.Contact(location=self.location, area_cm2=self.area_cm2)


@dataclass(frozen=True)
class PointOfInterest:
    """A point on the tip body (tip axes, from the tip origin), e.g. a tool corner."""
    name: str
    position_m: Sequence[float]
    contact: Optional[Contact] = None

    def to_pb(self):
        p = pb.PointOfInterest(name=self.name, position_m=vec3_pb(self.position_m,
                                                                   f"{self.name}.position_m"))
        if self.contact is not None:
            p.contact.CopyFrom(self.contact.to_pb())
        return p


@dataclass(frozen=True)
class BoxShape:
    """A box (tip axes, from the tip origin); rpy_rad turns its axes as URDF rpy."""
    centre_m: Sequence[float]
    half_extents_m: Sequence[float]
    rpy_rad: Sequence[float] = (0.0, 0.0, 0.0)

    def to_pb(self):
        return pb.PayloadShape(box=pb.BoxShape(
            centre_m=vec3_pb(self.centre_m, "payload.shape.box.centre_m"),
            half_extents_m=vec3_pb(self.half_extents_m, "payload.shape.box.half_extents_m"),
            rpy_rad=vec3_pb(self.rpy_rad, "payload.shape.box.rpy_rad")))


@dataclass(frozen=True)
class CylinderShape:
    """A cylinder about `axis` (any non-zero length; None: the tip's z axis)."""
    centre_m: Sequence[float]
    radius_m: float
    half_length_m: float
    axis: Optional[Sequence[float]] = None

    def to_pb(self):
        c = pb.CylinderShape(centre_m=vec3_pb(self.centre_m, "payload.shape.cylinder.centre_m"),
                             radius_m=self.radius_m, half_length_m=self.half_length_m)
        if self.axis is not None:
            c.axis.CopyFrom(vec3_pb(self.axis, "payload.shape.cylinder.axis"))
        return pb.PayloadShape(cylinder=c)


@dataclass(frozen=True)
class SphereShape:
    centre_m: Sequence[float]
    radius_m: float

    def to_pb(self):
        return pb.PayloadShape(sphere=pb.SphereShape(
            centre_m=vec3_pb(self.centre_m, "payload.shape.sphere.centre_m"),
            radius_m=self.radius_m))


@dataclass(frozen=True)
class HullShape:
    """The convex hull of 1 to 1024 points."""
    points_m: Sequence[Sequence[float]]

    def to_pb(self):
        return pb.PayloadShape(hull=pb.HullShape(points_m=[
            vec3_pb(p, f"payload.shape.hull.points_m[{i}]") for i, p in enumerate(self.points_m)]))


@dataclass(frozen=True)
class Payload:
    """A rigid payload on the tip: mass, centre of mass (tip axes) and the rotational inertia
    about it, as a 3x3 matrix or as (ixx, iyy, izz[, ixy, ixz, iyz]). With a shape (BoxShape,
    CylinderShape, SphereShape or HullShape) every configuration also evaluates the shape's
    leading point ("leading" in results), with leading_contact as its contact if given."""
    mass_kg: float
    com_m: Sequence[float] = (0.0, 0.0, 0.0)
    inertia_kgm2: Sequence = (0.0, 0.0, 0.0)
    shape: Optional[object] = None
    leading_contact: Optional[Contact] = None

    def to_pb(self):
        i = np.asarray(self.inertia_kgm2, dtype=float)
        if i.shape == (3, 3):
            i = np.array([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]])
        elif i.shape == (3,):
            i = np.concatenate([i, np.zeros(3)])
        elif i.shape != (6,):
            raise ValueError(f"payload.inertia_kgm2: {self.inertia_kgm2!r} must be a 3x3 matrix "
                             "or (ixx, iyy, izz[, ixy, ixz, iyz])")
        if self.leading_contact is not None and self.shape is None:
            raise ValueError("payload.leading_contact is the contact of the shape's leading "
                             "point; give a shape too")
        out = pb.Payload(mass_kg=self.mass_kg, com_m=vec3_pb(self.com_m, "payload.com_m"),
                         inertia_kgm2=pb.Inertia(ixx=i[0], iyy=i[1], izz=i[2], ixy=i[3],
                                                 ixz=i[4], iyz=i[5]))
        if self.shape is not None:
            out.shape.CopyFrom(self.shape if isinstance(self.shape, pb.PayloadShape)
                               else self.shape.to_pb())
        if self.leading_contact is not None:
            out.leading_contact.CopyFrom(self.leading_contact.to_pb())
        return out


def payload_pb(payload):
    """A Payload dataclass or a pb.Payload as the message."""
    return payload if isinstance(payload, pb.Payload) else payload.to_pb()


def point_pb(point):
    return point if isinstance(point, pb.PointOfInterest) else point.to_pb()


# ---------------------------------------------------------------------------------------------
# Robots


@dataclass(frozen=True)
class Joint:
    name: str
    prismatic: bool
    continuous: bool
    lower_limit_rad: float
    upper_limit_rad: float
    velocity_limit_radps: float  # 0: none given
    armature_kgm2: float
    acceleration_limit_radps2: float = 0.0  # 0: none given


@dataclass(frozen=True)
class LinkCapsule:
    """A capsule on a link (--link-capsule): radius and, in the link's frame, the segment
    (x1, y1, z1, x2, y2, z2); None: from the link's origin to its one child joint's."""
    link: str
    radius_m: float
    segment_m: Optional[Tuple[float, ...]] = None

    def to_pb(self):
        segment = () if self.segment_m is None else tuple(float(v) for v in self.segment_m)
        if len(segment) not in (0, 6):
            raise ValueError(f"link capsule of {self.link!r}: segment_m has {len(segment)} "
                             "values; give 6 (x1, y1, z1, x2, y2, z2) or None")
        return pb.LinkCapsule(link=self.link, radius_m=float(self.radius_m), segment_m=segment)

    @classmethod
    def from_pb(cls, c):
        return cls(c.link, c.radius_m, tuple(c.segment_m) if c.segment_m else None)


@dataclass(frozen=True)
class LinkRegions:
    """A link's ISO/TS 15066 body regions (--link-region)."""
    link: str
    regions: Tuple[str, ...]

    def to_pb(self):
        return pb.LinkRegions(link=self.link, regions=list(self.regions))

    @classmethod
    def from_pb(cls, r):
        return cls(r.link, tuple(r.regions))


@dataclass(frozen=True)
class LinkShape:
    """One shape on a moving link, with its source ("urdf_collision" or "link_capsule"); the
    fields of its kind are set (box: box_size_m; cylinder: radius_m, length_m; sphere:
    radius_m; capsule: radius_m, segment_m), the others are zero or empty."""
    link: str
    name: str
    kind: str
    source: str
    origin_m: Tuple[float, float, float]
    origin_rpy_rad: Tuple[float, float, float]
    box_size_m: Tuple[float, float, float]
    radius_m: float
    length_m: float
    segment_m: Tuple[float, ...]

    @classmethod
    def from_pb(cls, s):
        return cls(s.link, s.name, s.kind, s.source, _vec3_tuple(s.origin_m),
                   _vec3_tuple(s.origin_rpy_rad), _vec3_tuple(s.box_size_m), s.radius_m,
                   s.length_m, tuple(s.segment_m))


def _vec3_tuple(v):
    return (v.x, v.y, v.z)


@dataclass(frozen=True)
class Robot:
    id: int
    name: str
    base_link: str
    tip_link: str
    dof: int
    joints: Tuple[Joint, ...]
    content_hash: str
    map_count: int
    warnings: Tuple[str, ...]
    link_shapes: Tuple[LinkShape, ...] = ()    # on the moving links, with their source
    link_regions: Tuple[LinkRegions, ...] = ()  # as registered
    link_capsules: Tuple[LinkCapsule, ...] = ()  # as registered

    @property
    def lower_limits(self):
        return np.array([j.lower_limit_rad for j in self.joints])

    @property
    def upper_limits(self):
        return np.array([j.upper_limit_rad for j in self.joints])

    @property
    def velocity_limits(self):
        return np.array([j.velocity_limit_radps for j in self.joints])

    @classmethod
    def from_pb(cls, r):
        return cls(id=r.id, name=r.name, base_link=r.base_link, tip_link=r.tip_link, dof=r.dof,
                   joints=tuple(Joint(j.name, j.prismatic, j.continuous, j.lower_limit_rad,
                                      j.upper_limit_rad, j.velocity_limit_radps, j.armature_kgm2,
                                      j.acceleration_limit_radps2)
                                for j in r.joints),
                   content_hash=r.content_hash, map_count=r.map_count,
                   warnings=tuple(r.warnings),
                   link_shapes=tuple(LinkShape.from_pb(s) for s in r.link_shapes),
                   link_regions=tuple(LinkRegions.from_pb(g) for g in r.link_regions),
                   link_capsules=tuple(LinkCapsule.from_pb(c) for c in r.link_capsules))


# ---------------------------------------------------------------------------------------------
# QueryPoint


@dataclass(frozen=True)
class Velocity:
    """One maximum-velocity figure (docs/physics.md section 6)."""
    status: str  # "optimal", "unreachable", "invalid_input", "numerical_failure"
    velocity_mps: float
    off_axis_mps: float
    joint_velocity_radps: np.ndarray
    saturated_joints: Tuple[int, ...]
    iterations: int
    message: str

    @classmethod
    def from_pb(cls, v):
        return cls(status=_enum_name(pb.VelocityStatus, v.status, "VELOCITY_STATUS_"),
                   velocity_mps=v.velocity_mps, off_axis_mps=v.off_axis_mps,
                   joint_velocity_radps=np.array(v.joint_velocity_radps),
                   saturated_joints=tuple(v.saturated_joints), iterations=v.iterations,
                   message=v.message)


@dataclass(frozen=True)
class Velocities:
    omega_zero: Velocity
    omega_free: Velocity
    omega_axis: Optional[Velocity]  # with an axis only
    pseudo_inverse: Velocity
    worst_case_component: Velocity
    lever_arm: Velocity

    @classmethod
    def from_pb(cls, v):
        return cls(omega_zero=Velocity.from_pb(v.omega_zero),
                   omega_free=Velocity.from_pb(v.omega_free),
                   omega_axis=Velocity.from_pb(v.omega_axis) if v.HasField("omega_axis")
                   else None,
                   pseudo_inverse=Velocity.from_pb(v.pseudo_inverse),
                   worst_case_component=Velocity.from_pb(v.worst_case_component),
                   lever_arm=Velocity.from_pb(v.lever_arm))


@dataclass(frozen=True)
class SafeVelocity:
    """ISO/TS 15066 permitted speed of one body region for the point's reflected mass."""
    region: str
    permitted: bool
    v_max_mps: float
    reduced_mass_kg: float
    force_limit_n: float
    energy_limit_j: float
    allowed_velocity_mps: float
    robot_faster: bool
    binding: str  # "force" or "pressure"
    force_form_v_max_mps: float
    pressure_form_v_max_mps: Optional[float]
    pressure_force_n: Optional[float]
    note: str

    @classmethod
    def from_pb(cls, s):
        return cls(region=s.region, permitted=s.permitted, v_max_mps=s.v_max_mps,
                   reduced_mass_kg=s.reduced_mass_kg, force_limit_n=s.force_limit_n,
                   energy_limit_j=s.energy_limit_j, allowed_velocity_mps=s.allowed_velocity_mps,
                   robot_faster=s.robot_faster,
                   binding=_enum_name(pb.BindingLimit, s.binding, "BINDING_LIMIT_"),
                   force_form_v_max_mps=s.force_form_v_max_mps,
                   pressure_form_v_max_mps=s.pressure_form_v_max_mps
                   if s.HasField("pressure_form_v_max_mps") else None,
                   pressure_force_n=s.pressure_force_n if s.HasField("pressure_force_n")
                   else None,
                   note=s.note)


@dataclass(frozen=True)
class PointResult:
    name: str  # "tip", the point of interest's, or "leading"
    reflected_mass_kg: float  # exact, payload included; +inf when unreachable
    reachable: bool
    max_velocity: Velocities
    safe_velocity: Tuple[SafeVelocity, ...]
    position_m: np.ndarray

    @classmethod
    def from_pb(cls, p):
        return cls(name=p.name, reflected_mass_kg=p.reflected_mass.mass_kg,
                   reachable=p.reflected_mass.reachable,
                   max_velocity=Velocities.from_pb(p.max_velocity),
                   safe_velocity=tuple(SafeVelocity.from_pb(s) for s in p.safe_velocity),
                   position_m=_vec3(p.position_m))


@dataclass(frozen=True)
class MethodMass:
    method: str  # "exact", "schur", "rotation_locked", "point_mass"
    method_mass_kg: float
    exact_mass_kg: float
    relative_error: float


@dataclass(frozen=True)
class ConfigurationResult:
    joint_positions_rad: np.ndarray
    tip: PointResult
    points: Tuple[PointResult, ...]  # in request order
    leading: Optional[PointResult]  # with a payload shape
    method: Optional[MethodMass]

    @classmethod
    def from_pb(cls, c):
        method = None
        if c.HasField("method"):
            m = c.method
            method = MethodMass(_enum_name(pb.UpdateMethod, m.method, "UPDATE_METHOD_"),
                                m.method_mass.mass_kg, m.exact_mass.mass_kg, m.relative_error)
        return cls(joint_positions_rad=np.array(c.joint_positions_rad),
                   tip=PointResult.from_pb(c.tip),
                   points=tuple(PointResult.from_pb(p) for p in c.points),
                   leading=PointResult.from_pb(c.leading) if c.HasField("leading") else None,
                   method=method)


@dataclass(frozen=True)
class QueryResult:
    results: Tuple[ConfigurationResult, ...]  # in request order
    warnings: Tuple[str, ...]

    @classmethod
    def from_pb(cls, r):
        return cls(results=tuple(ConfigurationResult.from_pb(c) for c in r.results),
                   warnings=tuple(r.warnings))


# ---------------------------------------------------------------------------------------------
# Maps


@dataclass(frozen=True)
class Stats:
    """Percentiles of one figure over a cell's samples."""
    min: float
    p05: float
    median: float
    p95: float
    max: float

    @classmethod
    def from_pb(cls, s):
        return cls(s.min, s.p05, s.median, s.p95, s.max)


@dataclass(frozen=True)
class BuildProgress:
    phase: str  # "sampling" or "refining"
    fraction: float  # 0 to 1 within the phase
    elapsed_s: float


@dataclass(frozen=True)
class MapInfo:
    map_id: int
    robot_id: int
    sample_count: int
    cuboid_count: int
    checksum: str

    @classmethod
    def from_pb(cls, m):
        return cls(m.map_id, m.robot_id, m.sample_count, m.cuboid_count, m.checksum)


@dataclass(frozen=True)
class BuildResult:
    map: MapInfo
    from_cache: bool  # the map was stored already
    build_time_s: float


@dataclass(frozen=True)
class RegionFigures:
    region: str
    permitted: bool
    fraction_faster: float
    safe_velocity_mps: Stats
    allowed_velocity_mps: Stats
    binding: str
    limit_force_n: float
    pressure_force_n: Optional[float]
    note: str

    @classmethod
    def from_pb(cls, r):
        return cls(region=r.region, permitted=r.permitted, fraction_faster=r.fraction_faster,
                   safe_velocity_mps=Stats.from_pb(r.safe_velocity_mps),
                   allowed_velocity_mps=Stats.from_pb(r.allowed_velocity_mps),
                   binding=_enum_name(pb.BindingLimit, r.binding, "BINDING_LIMIT_"),
                   limit_force_n=r.limit_force_n,
                   pressure_force_n=r.pressure_force_n if r.HasField("pressure_force_n")
                   else None,
                   note=r.note)


@dataclass(frozen=True)
class PointFigures:
    name: str
    reflected_mass_kg: Stats
    omega_zero_mps: Optional[Stats]  # with velocities=True only
    omega_free_mps: Optional[Stats]
    lever_arm_mps: Optional[Stats]
    regions: Tuple[RegionFigures, ...]
    sample_mass_kg: np.ndarray  # with series_limit only
    sample_velocity_mps: np.ndarray

    @classmethod
    def from_pb(cls, p):
        v = p.has_velocities
        return cls(name=p.name, reflected_mass_kg=Stats.from_pb(p.reflected_mass_kg),
                   omega_zero_mps=Stats.from_pb(p.omega_zero_mps) if v else None,
                   omega_free_mps=Stats.from_pb(p.omega_free_mps) if v else None,
                   lever_arm_mps=Stats.from_pb(p.lever_arm_mps) if v else None,
                   regions=tuple(RegionFigures.from_pb(r) for r in p.regions),
                   sample_mass_kg=np.array(p.sample_mass_kg),
                   sample_velocity_mps=np.array(p.sample_velocity_mps))


@dataclass(frozen=True)
class PayloadCell:
    cuboid_id: int
    direction: int
    count: int
    points: Tuple[PointFigures, ...]  # "tip" first, then the points of interest


@dataclass(frozen=True)
class PayloadResult:
    map: MapInfo
    cells: Tuple[PayloadCell, ...]  # cuboid-major, then direction
    mass_matrix_evaluations: int  # 0: no dynamics recomputed
    warnings: Tuple[str, ...]

    @classmethod
    def from_pb(cls, r):
        return cls(map=MapInfo.from_pb(r.map),
                   cells=tuple(PayloadCell(c.cuboid_id, c.direction, c.count,
                                           tuple(PointFigures.from_pb(p) for p in c.points))
                               for c in r.cells),
                   mass_matrix_evaluations=r.mass_matrix_evaluations,
                   warnings=tuple(r.warnings))


@dataclass(frozen=True)
class Health:
    status: str  # "serving", "not_serving", "service_unknown", "unknown"

    @property
    def serving(self):
        return self.status == "serving"



# ---------------------------------------------------------------------------------------------
# Trajectories (docs/trajectory.md)

TRAJECTORY_DETAILS = {"waypoints": pb.TRAJECTORY_DETAIL_WAYPOINTS,
                      "every_sample": pb.TRAJECTORY_DETAIL_EVERY_SAMPLE,
                      "summary": pb.TRAJECTORY_DETAIL_SUMMARY}


def trajectory_detail_pb(detail):
    try:
        return TRAJECTORY_DETAILS[detail]
    except KeyError:
        raise ValueError(f"detail: {detail!r} must be one of {sorted(TRAJECTORY_DETAILS)}") \
            from None


@dataclass(frozen=True)
class TrajectoryPoint:
    """A point checked along a trajectory, with its own body regions (empty: the request's)."""
    point: PointOfInterest
    regions: Tuple[str, ...] = ()

    def to_pb(self):
        return pb.TrajectoryPoint(point=point_pb(self.point), regions=list(self.regions))


@dataclass(frozen=True)
class PointSpeed:
    """One point at one sample. Without motion (below 1e-9 m/s): direction, mass and permitted
    speed are None and ratio is 0."""
    speed_mps: float
    direction: Optional[np.ndarray]
    reflected_mass_kg: Optional[float]
    reachable: Optional[bool]
    permitted_mps: Optional[float]
    region: str
    binding: str
    ratio: float  # speed / permitted (inf: no contact permitted)

    @classmethod
    def from_pb(cls, p):
        mass = p.HasField("reflected_mass")
        return cls(speed_mps=p.speed_mps,
                   direction=_vec3(p.direction) if p.HasField("direction") else None,
                   reflected_mass_kg=p.reflected_mass.mass_kg if mass else None,
                   reachable=p.reflected_mass.reachable if mass else None,
                   permitted_mps=p.permitted_mps if p.HasField("permitted_mps") else None,
                   region=p.region, binding=_enum_name(pb.BindingLimit, p.binding,
                                                       "BINDING_LIMIT_"),
                   ratio=p.ratio)


@dataclass(frozen=True)
class TrajectorySample:
    segment: int  # between waypoints segment and segment + 1
    step: int  # 0 (at waypoint segment) to resolution + 1
    t_s: float
    joint_positions_rad: np.ndarray
    joint_velocities_radps: np.ndarray
    points: Tuple[PointSpeed, ...]  # in TrajectoryCheck.points order
    joint_velocity_ratio: float
    joint: int

    @classmethod
    def from_pb(cls, s):
        return cls(s.segment, s.step, s.t_s, np.array(s.joint_positions_rad),
                   np.array(s.joint_velocities_radps),
                   tuple(PointSpeed.from_pb(p) for p in s.points), s.joint_velocity_ratio,
                   s.joint)


@dataclass(frozen=True)
class CheckedPoint:
    name: str  # "tip", the point of interest's, or "leading"
    regions: Tuple[str, ...]


@dataclass(frozen=True)
class SpeedLimitLocation:
    """Where the ISO/TS 15066 speed limit binds."""
    segment: int
    step: int
    t_s: float
    point: str
    region: str
    speed_mps: float
    permitted_mps: float
    binding: str

    @classmethod
    def from_pb(cls, at):
        return cls(at.segment, at.step, at.t_s, at.point, at.region, at.speed_mps,
                   at.permitted_mps, _enum_name(pb.BindingLimit, at.binding, "BINDING_LIMIT_"))


@dataclass(frozen=True)
class JointLimitLocation:
    segment: int
    step: int
    t_s: float
    joint: str
    ratio: float  # |qd| / qd_max there


@dataclass(frozen=True)
class RetimedTrajectory:
    """The same path with new time stamps, within every limit when converged."""
    t_s: np.ndarray
    joint_positions_rad: np.ndarray  # (waypoints, joints), as given
    joint_velocities_radps: Optional[np.ndarray]  # when given, scaled
    segment_factors: np.ndarray  # each segment's duration multiplier (>= 1)
    added_time_s: float
    max_ratio: float
    passes: int
    converged: bool  # within every limit at its samples
    # Re-checked at 8x its samples (docs/trajectory.md, "Between the samples"):
    verified_max_ratio: float = 0.0
    verified_joint_velocity_ratio: float = 0.0
    holds_between_samples: bool = False  # both verified ratios <= 1 + 1e-9; else a warning

    @classmethod
    def from_pb(cls, r):
        given = len(r.waypoints) > 0 and len(r.waypoints[0].joint_velocities_radps) > 0
        return cls(t_s=np.array([w.t_s for w in r.waypoints]),
                   joint_positions_rad=np.array([list(w.joint_positions_rad)
                                                 for w in r.waypoints]),
                   joint_velocities_radps=np.array([list(w.joint_velocities_radps)
                                                    for w in r.waypoints]) if given else None,
                   segment_factors=np.array(r.segment_factors), added_time_s=r.added_time_s,
                   max_ratio=r.max_ratio, passes=r.passes, converged=r.converged,
                   verified_max_ratio=r.verified_max_ratio,
                   verified_joint_velocity_ratio=r.verified_joint_velocity_ratio,
                   holds_between_samples=r.holds_between_samples)


@dataclass(frozen=True)
class LimitingStretch:
    """What holds a time-optimal timing back over a stretch of the path: a joint's velocity or
    acceleration limit ("joint_velocity", "joint_acceleration"), or a point's ISO/TS 15066
    speed in a region ("point_speed")."""
    s_begin: float
    s_end: float
    t_begin_s: float
    t_end_s: float
    limit: str
    joint: str
    point: str
    region: str


@dataclass(frozen=True)
class TimeOptimalTiming:
    """The fastest safe timing of the spline path (docs/trajectory.md, "Time-optimal timing"):
    the grid's s, t, s-dot and s-ddot, the trajectory sampled every output period (t, q, qd, qdd
    as arrays of shape (k,) and (k, n)), what limits it where, and the limits re-checked at 8x
    the grid from scratch (converged: every verified ratio at or below 1 + 1e-9)."""
    duration_s: float
    converged: bool
    passes: int
    hermite: bool  # the path is the Hermite spline through the given velocities
    verified_max_ratio: float
    verified_joint_velocity_ratio: float
    verified_joint_acceleration_ratio: float
    grid_s: np.ndarray
    grid_t_s: np.ndarray
    grid_sdot: np.ndarray
    grid_sddot: np.ndarray
    t_s: np.ndarray
    joint_positions_rad: np.ndarray
    joint_velocities_radps: np.ndarray
    joint_accelerations_radps2: np.ndarray
    limiting: Tuple[LimitingStretch, ...]

    @classmethod
    def from_pb(cls, r):
        samples = r.samples
        return cls(
            duration_s=r.duration_s, converged=r.converged, passes=r.passes, hermite=r.hermite,
            verified_max_ratio=r.verified_max_ratio,
            verified_joint_velocity_ratio=r.verified_joint_velocity_ratio,
            verified_joint_acceleration_ratio=r.verified_joint_acceleration_ratio,
            grid_s=np.array([g.s for g in r.grid]), grid_t_s=np.array([g.t_s for g in r.grid]),
            grid_sdot=np.array([g.sdot for g in r.grid]),
            grid_sddot=np.array([g.sddot for g in r.grid]),
            t_s=np.array([x.t_s for x in samples]),
            joint_positions_rad=np.array([list(x.joint_positions_rad) for x in samples]),
            joint_velocities_radps=np.array([list(x.joint_velocities_radps) for x in samples]),
            joint_accelerations_radps2=np.array([list(x.joint_accelerations_radps2)
                                                 for x in samples]),
            limiting=tuple(LimitingStretch(
                l.s_begin, l.s_end, l.t_begin_s, l.t_end_s,
                _enum_name(pb.TimeOptimalLimit, l.limit, "TIME_OPTIMAL_LIMIT_"), l.joint, l.point,
                l.region) for l in r.limiting))


@dataclass(frozen=True)
class TrajectoryCheck:
    """A trajectory checked against ISO/TS 15066. iso_scaling is the largest uniform velocity
    scaling keeping every checked point at or below its permitted speed; velocity_scaling also
    respects the joint velocity limits (the factor a planner applies)."""
    points: Tuple[CheckedPoint, ...]
    samples: Tuple[TrajectorySample, ...]  # as the request's detail says
    checked_samples: int
    max_ratio: float
    iso_scaling: float
    limiting: Optional[SpeedLimitLocation]  # None when nothing moves
    joint_velocity_ratio: float
    joint_scaling: float
    joint_limiting: Optional[JointLimitLocation]
    segments_over_joint_limits: Tuple[int, ...]
    retimed: Optional[RetimedTrajectory]  # None when no retiming helps (iso_scaling 0)
    warnings: Tuple[str, ...]
    time_optimal: Optional[TimeOptimalTiming] = None  # time_optimal=True: set, and only this,
    # the points and the warnings
    # The input re-checked at 8x its samples (docs/trajectory.md, "Between the samples"):
    verified_max_ratio: float = 0.0
    verified_joint_velocity_ratio: float = 0.0
    verified_samples: int = 0

    @property
    def velocity_scaling(self):
        return min(self.iso_scaling, self.joint_scaling)

    @classmethod
    def from_pb(cls, r):
        j = r.joint_limiting
        return cls(points=tuple(CheckedPoint(p.name, tuple(p.regions)) for p in r.points),
                   samples=tuple(TrajectorySample.from_pb(s) for s in r.samples),
                   checked_samples=r.checked_samples, max_ratio=r.max_ratio,
                   iso_scaling=r.iso_scaling,
                   limiting=SpeedLimitLocation.from_pb(r.limiting) if r.HasField("limiting")
                   else None,
                   joint_velocity_ratio=r.joint_velocity_ratio, joint_scaling=r.joint_scaling,
                   joint_limiting=JointLimitLocation(j.segment, j.step, j.t_s, j.joint, j.ratio)
                   if r.HasField("joint_limiting") else None,
                   segments_over_joint_limits=tuple(r.segments_over_joint_limits),
                   retimed=RetimedTrajectory.from_pb(r.retimed) if r.HasField("retimed")
                   else None,
                   warnings=tuple(r.warnings),
                   time_optimal=TimeOptimalTiming.from_pb(r.time_optimal)
                   if r.HasField("time_optimal") else None,
                   verified_max_ratio=r.verified_max_ratio,
                   verified_joint_velocity_ratio=r.verified_joint_velocity_ratio,
                   verified_samples=r.verified_samples)


@dataclass(frozen=True)
class SpeedLimit:
    """The speed limit at one state of a stream (StreamSpeedLimit). scaling is the largest
    uniform velocity scaling keeping every point within its permitted speed at this state;
    velocity_scaling also respects the joint velocity limits (the factor a controller applies).
    points and warnings come with the first reply after each setup, empty otherwise."""
    sequence: int  # the state's number, from 1
    scaling: float
    max_ratio: float
    limiting: Optional[SpeedLimitLocation]  # None when nothing moves; segment, step, t_s unset
    joint_scaling: float
    points: Tuple[CheckedPoint, ...]
    warnings: Tuple[str, ...]

    @property
    def velocity_scaling(self):
        return min(self.scaling, self.joint_scaling)

    @classmethod
    def from_pb(cls, r):
        return cls(sequence=r.sequence, scaling=r.scaling, max_ratio=r.max_ratio,
                   limiting=SpeedLimitLocation.from_pb(r.limiting) if r.HasField("limiting")
                   else None,
                   joint_scaling=r.joint_scaling,
                   points=tuple(CheckedPoint(p.name, tuple(p.regions)) for p in r.points),
                   warnings=tuple(r.warnings))


def read_trajectory_csv(path):
    """(t, q) of a CSV of waypoints `t,q1..qn`: t of shape (k,), q of shape (k, n). A first
    line that is not numbers is a header."""
    rows = []
    with open(path) as f:
        for number, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                rows.append([float(v) for v in line.split(",")])
            except ValueError:
                if number == 1:
                    continue  # header
                raise ValueError(f"{path}:{number}: {line!r} is not a row of numbers "
                                 "t,q1..qn") from None
            if len(rows[-1]) < 2:
                raise ValueError(f"{path}:{number}: {line!r} needs a time and at least one "
                                 "joint position")
            if len(rows[-1]) != len(rows[0]):
                raise ValueError(f"{path}:{number}: {line!r} has {len(rows[-1]) - 1} joint "
                                 f"positions, the first row {len(rows[0]) - 1}")
    if not rows:
        raise ValueError(f"{path}: no waypoints")
    data = np.array(rows)
    return data[:, 0], data[:, 1:]
