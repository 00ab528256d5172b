#!/usr/bin/env python3
"""A short Safety Map client: health, robots, build the PUMA 560 map, apply the paper's payload
to it and query one configuration. Uses the safetymap package (docs/clients.md):

    python3 -m venv --system-site-packages venv
    venv/bin/pip install --no-index --no-build-isolation ./client/python
    venv/bin/python client/python/safetymap_example.py --server 127.0.0.1:50051

(or, from a build tree, PYTHONPATH=build/proto/python /usr/bin/python3 ...).

A server with --tokens-file wants a bearer token: SAFETYMAP_TOKEN (or --token, which other users
can see in the process list). Building the map needs an admin token.

The last line printed is a JSON summary (for scripts and tests).
"""
import argparse
import json
import sys

try:
    import safetymap
except ImportError as error:
    sys.exit(f"safetymap_example: {error}: install the safetymap package (pip install "
             "./client/python) or put build/proto/python on PYTHONPATH")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", default="127.0.0.1:50051")
    parser.add_argument("--robot", default="puma560")
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds per call")
    parser.add_argument("--token", default=safetymap.token_from_environment(),
                        help="bearer token (default: $SAFETYMAP_TOKEN)")
    args = parser.parse_args()

    with safetymap.Client(args.server, token=args.token, timeout=args.timeout) as client:
        if not client.health().serving:
            sys.exit("safetymap_example: the server is not SERVING")

        robots = client.robots()
        for r in robots:
            print(f"robot {r.id} {r.name}: {r.dof} joints, {r.base_link} -> {r.tip_link}")

        # Build (or fetch) the payload-free map, following its progress.
        def progress(p):
            print(f"\rbuilding {100 * p.fraction:3.0f}%", end="", file=sys.stderr)

        result = client.build_map(args.robot, samples=args.samples, on_progress=progress)
        print(file=sys.stderr)
        print(f"map {result.map.map_id}: {result.map.sample_count} samples in "
              f"{result.map.cuboid_count} cuboids (from the store: {result.from_cache})")

        # The paper's payload: 2 kg, centre of mass (0.05, 0.01, 0.015) m, inertia diag(0.2, 0.3, 0.4).
        payload = safetymap.Payload(mass_kg=2.0, com_m=(0.05, 0.01, 0.015),
                                    inertia_kgm2=(0.2, 0.3, 0.4))
        tool = safetymap.PointOfInterest("tool", (0.0, 0.0, 0.1))
        update = client.update_payload(result.map.map_id, payload, points=[tool], cuboids=[0],
                                       regions=["hand_fingers"])
        for cell in update.cells:
            tip = cell.points[0]
            print(f"cuboid {cell.cuboid_id} direction {cell.direction}: tip mass median "
                  f"{tip.reflected_mass_kg.median:.3f} kg, hand safe velocity median "
                  f"{tip.regions[0].safe_velocity_mps.median:.3f} m/s")

        # One configuration with the payload, along +x.
        query = client.query(args.robot, [0.3, 0.8, -1.2, 0.4, 0.9, 0.2], (1.0, 0.0, 0.0),
                             payload=payload, points=[tool], regions=["hand_fingers"])
        r = query.results[0]
        print(f"reflected mass at the tip {r.tip.reflected_mass_kg:.4f} kg, at the tool "
              f"{r.points[0].reflected_mass_kg:.4f} kg; max velocity omega_free "
              f"{r.tip.max_velocity.omega_free.velocity_mps:.4f} m/s; hand safe velocity "
              f"{r.tip.safe_velocity[0].v_max_mps:.4f} m/s")

        print(json.dumps({
            "robots": [robot.name for robot in robots],
            "map_id": result.map.map_id,
            "cells": len(update.cells),
            "tip_reflected_mass_kg": r.tip.reflected_mass_kg,
            "tool_reflected_mass_kg": r.points[0].reflected_mass_kg,
            "omega_free_mps": r.tip.max_velocity.omega_free.velocity_mps,
            "hand_safe_velocity_mps": r.tip.safe_velocity[0].v_max_mps,
        }))


if __name__ == "__main__":
    try:
        main()
    except safetymap.SafetyMapError as error:
        sys.exit(f"safetymap_example: {error}")
