#!/usr/bin/env python3
"""A short Safety Map client: health, robots, build the PUMA 560 map, apply the paper's payload
to it and query one configuration. Uses Debian's python3-grpcio and python3-protobuf with the
stubs generated at build time (build/proto/python):

    PYTHONPATH=build/proto/python /usr/bin/python3 client/python/safetymap_example.py \
        --server 127.0.0.1:50051

A server with --tokens-file wants a bearer token: SAFETYMAP_TOKEN (or --token, which other users
can see in the process list). Building the map needs an admin token.

The last line printed is a JSON summary (for scripts and tests).
"""
import argparse
import json
import os
import sys

import grpc

try:
    from safetymap.v1 import safetymap_pb2 as pb
    from safetymap.v1 import safetymap_pb2_grpc as rpc
except ImportError:
    sys.exit("safetymap_example: put the generated stubs on PYTHONPATH (build/proto/python)")

HEALTH_CHECK = "/grpc.health.v1.Health/Check"
SERVING = 1


def health(channel, timeout):
    """grpc.health.v1 Check for the whole server. The two messages are tiny, so they are encoded
    by hand: an empty request, and a reply whose field 1 is the status."""
    reply = channel.unary_unary(HEALTH_CHECK)(b"", timeout=timeout)
    return reply[1] if len(reply) >= 2 and reply[0] == 0x08 else 0


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", default="127.0.0.1:50051")
    parser.add_argument("--robot", default="puma560")
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds per call")
    parser.add_argument("--token", default=os.environ.get("SAFETYMAP_TOKEN", ""),
                        help="bearer token (default: $SAFETYMAP_TOKEN)")
    args = parser.parse_args()
    # Sent with every call as "authorization: Bearer <token>".
    metadata = [("authorization", "Bearer " + args.token)] if args.token else None

    with grpc.insecure_channel(args.server) as channel:
        if health(channel, args.timeout) != SERVING:
            sys.exit("safetymap_example: the server is not SERVING")
        stub = rpc.SafetyMapStub(channel)

        robots = stub.ListRobots(pb.ListRobotsRequest(), timeout=args.timeout, metadata=metadata).robots
        for r in robots:
            print(f"robot {r.id} {r.name}: {r.dof} joints, {r.base_link} -> {r.tip_link}")

        # Build (or fetch) the payload-free map, following its progress.
        result = None
        request = pb.BuildMapRequest(robot=args.robot, params=pb.MapParameters(samples=args.samples))
        for message in stub.BuildMap(request, timeout=args.timeout, metadata=metadata):
            if message.HasField("progress"):
                print(f"\rbuilding {100 * message.progress.fraction:3.0f}%", end="", file=sys.stderr)
            else:
                result = message.result
        print(file=sys.stderr)
        print(f"map {result.map.map_id}: {result.map.sample_count} samples in "
              f"{result.map.cuboid_count} cuboids (from the store: {result.from_cache})")

        # The paper's payload: 2 kg, centre of mass (0.05, 0.01, 0.015) m, inertia diag(0.2, 0.3, 0.4).
        payload = pb.Payload(mass_kg=2.0, com_m=pb.Vec3(x=0.05, y=0.01, z=0.015),
                             inertia_kgm2=pb.Inertia(ixx=0.2, iyy=0.3, izz=0.4))
        tool = pb.PointOfInterest(name="tool", position_m=pb.Vec3(z=0.1))
        update = stub.UpdatePayload(pb.UpdatePayloadRequest(
            map=pb.MapSelector(map_id=result.map.map_id), payload=payload, points=[tool],
            cuboids=[0], regions=["hand_fingers"]), timeout=args.timeout, metadata=metadata)
        for cell in update.cells:
            tip = cell.points[0]
            print(f"cuboid {cell.cuboid_id} direction {cell.direction}: tip mass median "
                  f"{tip.reflected_mass_kg.median:.3f} kg, hand safe velocity median "
                  f"{tip.regions[0].safe_velocity_mps.median:.3f} m/s")

        # One configuration with the payload, along +x.
        query = stub.QueryPoint(pb.QueryPointRequest(
            robot=args.robot,
            configurations=[pb.Configuration(joint_positions_rad=[0.3, 0.8, -1.2, 0.4, 0.9, 0.2])],
            direction=pb.Vec3(x=1.0), payload=payload, points=[tool], regions=["hand_fingers"]),
            timeout=args.timeout, metadata=metadata)
        r = query.results[0]
        print(f"reflected mass at the tip {r.tip.reflected_mass.mass_kg:.4f} kg, at the tool "
              f"{r.points[0].reflected_mass.mass_kg:.4f} kg; max velocity omega_free "
              f"{r.tip.max_velocity.omega_free.velocity_mps:.4f} m/s; hand safe velocity "
              f"{r.tip.safe_velocity[0].v_max_mps:.4f} m/s")

        print(json.dumps({
            "robots": [r.name for r in robots],
            "map_id": result.map.map_id,
            "cells": len(update.cells),
            "tip_reflected_mass_kg": r.tip.reflected_mass.mass_kg,
            "tool_reflected_mass_kg": r.points[0].reflected_mass.mass_kg,
            "omega_free_mps": r.tip.max_velocity.omega_free.velocity_mps,
            "hand_safe_velocity_mps": r.tip.safe_velocity[0].v_max_mps,
        }))


if __name__ == "__main__":
    try:
        main()
    except grpc.RpcError as error:
        sys.exit(f"safetymap_example: {error.code().name}: {error.details()}")
