"""safetymap.Client: a typed client of safetymapd over the generated stubs (docs/clients.md)."""
import os
import re
from dataclasses import dataclass
from typing import Callable, Optional

import grpc
import numpy as np

from safetymap.types import (BuildProgress, BuildResult, Health, LinkCapsule, LinkRegions,
                             MapInfo, PayloadResult, QueryResult, Robot, SpeedLimit, TrajectoryCheck, TrajectoryPoint,
                             contact_type_pb, payload_pb, point_pb, trajectory_detail_pb,
                             vec3_pb)
from safetymap.v1 import safetymap_pb2 as pb
from safetymap.v1 import safetymap_pb2_grpc as pb_grpc

_BEARER_TOKEN = re.compile(r"[A-Za-z0-9\-._~+/]+=*")
_HEALTH_CHECK = "/grpc.health.v1.Health/Check"
_HEALTH_STATUS = {0: "unknown", 1: "serving", 2: "not_serving", 3: "service_unknown"}
_MAX_MESSAGE_BYTES = 256 << 20


class SafetyMapError(Exception):
    """A failed call: `code` is the grpc.StatusCode, `message` the server's message."""

    def __init__(self, code, message):
        super().__init__(f"{code.name}: {message}")
        self.code = code
        self.message = message


@dataclass(frozen=True)
class Tls:
    """TLS towards the server, PEM bytes: the CA that signed its certificate (None: the system
    roots), a client certificate and key for mutual TLS, the name expected in the server's
    certificate (None: the target's host)."""
    root_certificates: Optional[bytes] = None
    certificate_chain: Optional[bytes] = None
    private_key: Optional[bytes] = None
    server_name: Optional[str] = None

    @classmethod
    def from_files(cls, ca=None, cert=None, key=None, server_name=None):
        def read(path):
            if path is None:
                return None
            with open(path, "rb") as f:
                return f.read()
        return cls(read(ca), read(cert), read(key), server_name)


def _health_request(service):
    """grpc.health.v1.HealthCheckRequest{service} encoded by hand (field 1, a string): the
    health proto is not generated here, as a generated grpc/health package would shadow
    grpcio's `grpc`."""
    data = service.encode()
    if len(data) > 127:
        raise ValueError(f"service: {service!r} is longer than 127 bytes")
    return b"\x0a" + bytes([len(data)]) + data if data else b""


class Client:
    """A connection to safetymapd.

    Client("127.0.0.1:50051"), Client(target, token="...") for a server with --tokens-file,
    Client(target, tls=True) (system roots) or tls=Tls.from_files(ca="ca.pem"). A target
    dns:///name:port or ipv4:a:port,b:port spreads the calls over every address (round robin).
    `timeout` is each call's deadline in seconds (None: none). Every failed call raises
    SafetyMapError with the status code and the server's message.
    """

    def __init__(self, target, token=None, tls=False, timeout=None):
        if token is not None and not _BEARER_TOKEN.fullmatch(token):
            raise ValueError("token: not a bearer token (letters, digits and -._~+/, then "
                             "any '=')")
        if timeout is not None and not timeout > 0:
            raise ValueError(f"timeout: {timeout!r} must be a number of seconds > 0 (None: no "
                             "deadline)")
        self.target = target
        self.timeout = timeout
        self.metadata = (("authorization", "Bearer " + token),) if token else None
        options = [("grpc.max_receive_message_length", _MAX_MESSAGE_BYTES),
                   ("grpc.max_send_message_length", _MAX_MESSAGE_BYTES)]
        if target.startswith(("dns:", "ipv4:", "ipv6:")):
            options.append(("grpc.lb_policy_name", "round_robin"))
        if tls is False or tls is None:
            self.channel = grpc.insecure_channel(target, options=options)
        else:
            settings = Tls() if tls is True else tls
            if (settings.certificate_chain is None) != (settings.private_key is None):
                raise ValueError("tls: give certificate_chain and private_key together")
            if settings.server_name:
                options.append(("grpc.ssl_target_name_override", settings.server_name))
            credentials = grpc.ssl_channel_credentials(settings.root_certificates,
                                                       settings.private_key,
                                                       settings.certificate_chain)
            self.channel = grpc.secure_channel(target, credentials, options=options)
        self.stub = pb_grpc.SafetyMapStub(self.channel)

    def close(self):
        self.channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def call(self, method, request):
        """One unary call of the stub (e.g. client.call(client.stub.GetMap, request)), with the
        client's deadline and token; a failure raises SafetyMapError."""
        try:
            return method(request, timeout=self.timeout, metadata=self.metadata)
        except grpc.RpcError as error:
            raise SafetyMapError(error.code(), error.details()) from None

    # -----------------------------------------------------------------------------------------

    def health(self, service=""):
        """grpc.health.v1 Check of `service` (empty: the whole server)."""
        check = self.channel.unary_unary(_HEALTH_CHECK)
        reply = self.call(check, _health_request(service))
        status = reply[1] if len(reply) >= 2 and reply[0] == 0x08 else 0
        return Health(_HEALTH_STATUS.get(status, "unknown"))

    def robots(self):
        """Every registered robot, as Robot dataclasses."""
        return [Robot.from_pb(r) for r in self.call(self.stub.ListRobots,
                                                    pb.ListRobotsRequest()).robots]

    def robot(self, robot):
        """One robot by name or id."""
        reply = self.call(self.stub.GetRobot, pb.GetRobotRequest(robot=str(robot)))
        return Robot.from_pb(reply.robot)

    def register_robot(self, name, urdf, *, base_link="", tip_link="", link_capsules=(),
                       link_regions=None):
        """RegisterRobot (admin role): a URDF's text with capsules on links (LinkCapsule) and each
        link's body regions (LinkRegions, or a dict {link: [regions]}); returns the stored Robot
        with its link shapes (the URDF's collision primitives and the capsules). Registering the
        same content again returns the stored robot."""
        if isinstance(link_regions, dict):
            link_regions = [LinkRegions(link, tuple(regions))
                            for link, regions in link_regions.items()]
        request = pb.RegisterRobotRequest(
            name=name, urdf=urdf, base_link=base_link, tip_link=tip_link,
            link_capsules=[c if isinstance(c, pb.LinkCapsule) else c.to_pb()
                           for c in link_capsules],
            link_regions=[g if isinstance(g, pb.LinkRegions) else g.to_pb()
                          for g in (link_regions or ())])
        return Robot.from_pb(self.call(self.stub.RegisterRobot, request).robot)

    def query(self, robot, q, direction, *, payload=None, points=(), regions=(),
              contact="transient", axis=None, method=None):
        """QueryPoint: reflected masses, every velocity mode and the safe velocity per region.

        q: one configuration (n,) or a batch (k, n), rad (m for prismatic joints); direction:
        the motion direction u (base axes); payload: Payload (or pb.Payload); points:
        PointOfInterest objects; regions: ISO/TS 15066 body regions (e.g. "hand_fingers");
        contact: "transient" or "quasi_static"; axis: also omega_axis about it; method: the
        update law for MethodMass ("exact", "schur", "rotation_locked", "point_mass").
        """
        configurations = np.atleast_2d(np.asarray(q, dtype=float))
        if configurations.ndim != 2:
            raise ValueError(f"q: shape {np.shape(q)} must be (n,) or (k, n)")
        request = pb.QueryPointRequest(
            robot=str(robot),
            configurations=[pb.Configuration(joint_positions_rad=row) for row in configurations],
            direction=vec3_pb(direction, "direction"), points=[point_pb(p) for p in points],
            regions=list(regions), contact=contact_type_pb(contact))
        if axis is not None:
            request.axis.CopyFrom(vec3_pb(axis, "axis"))
        if payload is not None:
            request.payload.CopyFrom(payload_pb(payload))
        if method is not None:
            methods = ["exact", "schur", "rotation_locked", "point_mass"]
            if method not in methods:
                raise ValueError(f"method: {method!r} must be one of {methods}")
            request.method = pb.UpdateMethod.Value("UPDATE_METHOD_" + method.upper())
        return QueryResult.from_pb(self.call(self.stub.QueryPoint, request))

    def build_map(self, robot, *, samples=None, seed=None, cuboid_side_m=None, threads=0,
                  on_progress: Optional[Callable[[BuildProgress], None]] = None):
        """BuildMap (or the stored map of the same parameters) to its end; on_progress sees
        every BuildProgress."""
        params = pb.MapParameters()
        if samples is not None:
            params.samples = samples
        if seed is not None:
            params.seed = seed
        if cuboid_side_m is not None:
            params.cuboid_side_m = cuboid_side_m
        request = pb.BuildMapRequest(robot=str(robot), params=params, threads=threads)
        result = None
        stream = self.stub.BuildMap(request, timeout=self.timeout, metadata=self.metadata)
        try:
            for message in stream:
                if message.HasField("progress") and on_progress is not None:
                    p = message.progress
                    phase = pb.BuildPhase.Name(p.phase)[len("BUILD_PHASE_"):].lower()
                    on_progress(BuildProgress(phase, p.fraction, p.elapsed_s))
                elif message.HasField("result"):
                    result = message.result
        except grpc.RpcError as error:
            raise SafetyMapError(error.code(), error.details()) from None
        except BaseException:
            stream.cancel()  # the caller gave up: the server stops the build
            raise
        if result is None:
            raise SafetyMapError(grpc.StatusCode.INTERNAL,
                                 "BuildMap ended without a result message")
        return BuildResult(MapInfo.from_pb(result.map), result.from_cache, result.build_time_s)

    def update_payload(self, map_id, payload, *, points=(), cuboids=(), directions=(),
                       regions=(), contact="transient", velocities=False, series_limit=0):
        """UpdatePayload: a payload and points of interest on the stored map `map_id`, per
        cuboid and direction (all when `cuboids` / `directions` are empty)."""
        request = pb.UpdatePayloadRequest(
            map=pb.MapSelector(map_id=map_id), payload=payload_pb(payload),
            points=[point_pb(p) for p in points], cuboids=list(cuboids),
            directions=list(directions), regions=list(regions), contact=contact_type_pb(contact),
            velocities=velocities, series_limit=series_limit)
        return PayloadResult.from_pb(self.call(self.stub.UpdatePayload, request))

    def check_trajectory(self, robot, t, q, *, regions, qd=None, payload=None, points=(),
                         contact="transient", resolution=0, detail="waypoints",
                         time_optimal=False, acceleration_limits=None, grid_points=0,
                         output_period_s=0.0):
        """CheckTrajectory: the joint trajectory through waypoints (t[k], q[k]) checked against
        ISO/TS 15066 (docs/trajectory.md). Returns a TrajectoryCheck: iso_scaling (the velocity
        scaling factor), where the limit binds, the joint-velocity factor, the retimed
        trajectory and the assumptions applied (warnings).

        t: (k,) s, strictly increasing; q: (k, n) rad; qd: (k, n) rad/s at every waypoint, or
        None (each segment at the constant velocity of its linear interpolation); regions: the
        default body regions (required: at least one must apply to every point); points:
        PointOfInterest or TrajectoryPoint (with its own regions); resolution: samples checked
        strictly between two waypoints; detail: which samples the result lists, "waypoints",
        "every_sample" or "summary" (none).

        time_optimal=True asks for the fastest safe timing of the spline path through the
        waypoints instead (result.time_optimal, a TimeOptimalTiming; docs/trajectory.md) under
        the joint velocity and acceleration limits and ISO/TS 15066: acceleration_limits is one
        number for every joint, a sequence in the robot's joint order, or a dict by joint name
        (rad/s^2, m/s^2 for prismatic joints); the server refuses the request naming the joints
        without one. grid_points: grid intervals (0: 1000); output_period_s: the period of the
        sampled trajectory (0: 0.001 s). resolution and detail do not apply then.
        """
        times = np.asarray(t, dtype=float).reshape(-1)
        positions = np.asarray(q, dtype=float)
        if positions.ndim != 2 or positions.shape[0] != times.shape[0]:
            raise ValueError(f"q: shape {positions.shape} must be (len(t), joints) = "
                             f"({times.shape[0]}, n)")
        velocities = None
        if qd is not None:
            velocities = np.asarray(qd, dtype=float)
            if velocities.shape != positions.shape:
                raise ValueError(f"qd: shape {velocities.shape} must be q's, {positions.shape}")
        if isinstance(regions, str):
            regions = [regions]
        request = pb.CheckTrajectoryRequest(
            robot=str(robot), regions=list(regions), contact=contact_type_pb(contact),
            resolution=resolution, detail=trajectory_detail_pb(detail),
            points=[(p if isinstance(p, TrajectoryPoint) else TrajectoryPoint(p)).to_pb()
                    for p in points])
        for k in range(times.shape[0]):
            w = request.waypoints.add(t_s=times[k], joint_positions_rad=positions[k])
            if velocities is not None:
                w.joint_velocities_radps.extend(velocities[k])
        if payload is not None:
            request.payload.CopyFrom(payload_pb(payload))
        if time_optimal:
            request.timing = pb.TRAJECTORY_TIMING_TIME_OPTIMAL
            request.grid_points = grid_points
            request.output_period_s = output_period_s
            if isinstance(acceleration_limits, dict):
                for joint, limit in acceleration_limits.items():
                    request.acceleration_limits.add(joint=str(joint), limit_radps2=float(limit))
            elif np.ndim(acceleration_limits) == 0 and acceleration_limits is not None:
                request.acceleration_limit_all_radps2 = float(acceleration_limits)
            elif acceleration_limits is not None:
                request.joint_acceleration_limits_radps2.extend(
                    np.asarray(acceleration_limits, dtype=float).reshape(-1))
        elif acceleration_limits is not None or grid_points or output_period_s:
            raise ValueError("acceleration_limits, grid_points and output_period_s apply to "
                             "time_optimal=True only")
        return TrajectoryCheck.from_pb(self.call(self.stub.CheckTrajectory, request))

    def speed_limits(self, robot, states, *, regions, payload=None, points=(),
                     contact="transient"):
        """StreamSpeedLimit for a controller's loop: an iterator of SpeedLimit, one per state
        of `states` and in its order, each as soon as the server answers it.

        states: an iterable of (q, qd) pairs, rad and rad/s (m, m/s for prismatic joints),
        typically a generator that yields the robot's state each cycle; the stream ends when
        it ends. regions, payload, points, contact: as check_trajectory's. The stream has no
        deadline (the client's timeout is per call); the server ends it after its
        --stream-idle-seconds without a state. A state the server refuses raises
        SafetyMapError naming the message and the field; a state that is not two sequences of
        numbers raises ValueError after the replies to the states before it. Leaving the loop
        early cancels the stream.
        """
        if isinstance(regions, str):
            regions = [regions]
        setup = pb.SpeedLimitSetup(
            robot=str(robot), regions=list(regions), contact=contact_type_pb(contact),
            points=[(p if isinstance(p, TrajectoryPoint) else TrajectoryPoint(p)).to_pb()
                    for p in points])
        if payload is not None:
            setup.payload.CopyFrom(payload_pb(payload))
        refused = []  # a state that could not be sent: raised once its predecessors are answered

        def requests():
            for k, state in enumerate(states):
                try:
                    q, qd = state
                    message = pb.SpeedLimitRequest(
                        sequence=k + 1,
                        joint_positions_rad=np.asarray(q, dtype=float).reshape(-1),
                        joint_velocities_radps=np.asarray(qd, dtype=float).reshape(-1))
                except (TypeError, ValueError) as error:
                    refused.append(ValueError(f"states[{k}]: {error}; each state is (q, qd), "
                                              "two sequences of numbers"))
                    return
                if k == 0:
                    message.setup.CopyFrom(setup)
                yield message

        stream = self.stub.StreamSpeedLimit(requests(), metadata=self.metadata)
        try:
            for reply in stream:
                yield SpeedLimit.from_pb(reply)
        except grpc.RpcError as error:
            raise SafetyMapError(error.code(), error.details()) from None
        except BaseException:
            stream.cancel()  # the caller left the loop: the server ends the stream
            raise
        if refused:
            raise refused[0]


def token_from_environment():
    """$SAFETYMAP_TOKEN, or None."""
    return os.environ.get("SAFETYMAP_TOKEN") or None
