"""Typed Python client of the Safety Map service (safetymapd): reflected mass, maximum and
ISO/TS 15066 safe velocities, payloads on stored maps and trajectory checks, as dataclasses with
numpy arrays. docs/clients.md; the generated messages and stubs are safetymap.v1."""
from importlib.metadata import PackageNotFoundError, version

from safetymap.client import Client, SafetyMapError, Tls, token_from_environment
from safetymap.types import (BoxShape, CylinderShape, HullShape, SphereShape,
                             BuildProgress, BuildResult, ConfigurationResult, Contact, Health,
                             Joint, LinkCapsule, LinkRegions, LinkShape, MapInfo, MethodMass,
                             Payload, PayloadCell, PayloadResult,
                             PointFigures, PointOfInterest, PointResult, QueryResult,
                             RegionFigures, Robot, SafeVelocity, Stats, Velocities, Velocity,
                             CheckedPoint, JointLimitLocation, PointSpeed, RetimedTrajectory,
                             LimitingStretch, SpeedLimit, SpeedLimitLocation,
                             TimeOptimalTiming, TrajectoryCheck, TrajectoryPoint,
                             TrajectorySample, read_trajectory_csv)

try:
    __version__ = version("safetymap")
except PackageNotFoundError:  # used from the build tree, not installed
    __version__ = None

__all__ = ["Client", "SafetyMapError", "Tls", "token_from_environment", "BoxShape",
           "CylinderShape", "HullShape", "SphereShape", "BuildProgress",
           "BuildResult", "ConfigurationResult", "Contact", "Health", "Joint", "LinkCapsule",
           "LinkRegions", "LinkShape", "MapInfo",
           "MethodMass", "Payload", "PayloadCell", "PayloadResult", "PointFigures",
           "PointOfInterest", "PointResult", "QueryResult", "RegionFigures", "Robot",
           "SafeVelocity", "Stats", "Velocities", "Velocity", "CheckedPoint",
           "JointLimitLocation", "PointSpeed", "RetimedTrajectory", "LimitingStretch",
           "SpeedLimit", "SpeedLimitLocation", "TimeOptimalTiming", "TrajectoryCheck", "TrajectoryPoint", "TrajectorySample", "read_trajectory_csv"]
