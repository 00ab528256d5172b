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
class Payload:
    """A rigid payload on the tip: mass, centre of mass (tip axes) and the rotational inertia
    about it, as a 3x3 matrix or as (ixx, iyy, izz[, ixy, ixz, iyz])."""
    mass_kg: float
    com_m: Sequence[float] = (0.0, 0.0, 0.0)
    inertia_kgm2: Sequence = (0.0, 0.0, 0.0)

    def to_pb(self):
        i = np.asarray(self.inertia_kgm2, dtype=float)
        if i.shape == (3, 3):
            i = np.array([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]])
        elif i.shape == (3,):
            i = np.concatenate([i, np.zeros(3)])
        elif i.shape != (6,):
            raise ValueError(f"payload.inertia_kgm2: {self.inertia_kgm2!r} must be a 3x3 matrix "
                             "or (ixx, iyy, izz[, ixy, ixz, iyz])")
        return pb.Payload(mass_kg=self.mass_kg, com_m=vec3_pb(self.com_m, "payload.com_m"),
                          inertia_kgm2=pb.Inertia(ixx=i[0], iyy=i[1], izz=i[2], ixy=i[3],
                                                  ixz=i[4], iyz=i[5]))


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
                                      j.upper_limit_rad, j.velocity_limit_radps, j.armature_kgm2)
                                for j in r.joints),
                   content_hash=r.content_hash, map_count=r.map_count,
                   warnings=tuple(r.warnings))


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

