#!/usr/bin/env python3
"""A trajectory turned into a velocity scaling factor: the waypoints of a CSV `t,q1..qn` (a
header line is skipped) checked by safetymapd against ISO/TS 15066 (CheckTrajectory,
docs/trajectory.md) for the body regions the robot may strike:

    venv/bin/python client/python/trajectory_scaling.py examples/trajectories/ur5e_sweep.csv \
        --robot ur5e --region hand_fingers --server 127.0.0.1:50051

Prints the factor a planner applies to every joint velocity (the ISO/TS 15066 factor and the
joint-velocity factor, the smaller of them), where the speed limit binds, the retimed duration
and the assumptions the server applied. The last line is a JSON summary (for scripts and tests).
A server with --tokens-file wants SAFETYMAP_TOKEN.
"""
import argparse
import json
import sys

try:
    import safetymap
except ImportError as error:
    sys.exit(f"trajectory_scaling: {error}: install the safetymap package (pip install "
             "./client/python) or put build/proto/python on PYTHONPATH")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("csv", help="waypoints t,q1..qn (s, rad)")
    parser.add_argument("--robot", required=True)
    parser.add_argument("--region", action="append", default=None,
                        help="body region the robot may strike (repeatable; default "
                             "hand_fingers)")
    parser.add_argument("--contact", default="transient", choices=["transient", "quasi_static"])
    parser.add_argument("--resolution", type=int, default=4,
                        help="samples checked between two waypoints")
    parser.add_argument("--server", default="127.0.0.1:50051")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds per call")
    args = parser.parse_args()

    try:
        t, q = safetymap.read_trajectory_csv(args.csv)
    except (OSError, ValueError) as error:
        sys.exit(f"trajectory_scaling: {error}")
    regions = args.region or ["hand_fingers"]
    with safetymap.Client(args.server, token=safetymap.token_from_environment(),
                          timeout=args.timeout) as client:
        check = client.check_trajectory(args.robot, t, q, regions=regions, contact=args.contact,
                                        resolution=args.resolution, detail="summary")

    print(f"trajectory: {len(t)} waypoints over {t[-1] - t[0]:.3f} s, "
          f"{check.checked_samples} samples checked")
    print(f"velocity scaling factor: {check.velocity_scaling:.6f} (ISO/TS 15066 "
          f"{check.iso_scaling:.6f}, joint velocity limits {check.joint_scaling:.6f})")
    if check.limiting is not None:
        at = check.limiting
        print(f"binding at t = {at.t_s:.4f} s: {at.point} on {at.region}, {at.speed_mps:.4f} m/s "
              f"where {at.permitted_mps:.4f} m/s is permitted ({at.binding} limit)")
    if check.retimed is not None:
        print(f"retimed: {check.retimed.added_time_s:.4f} s longer, "
              f"{'within every limit' if check.retimed.converged else 'NOT converged'}")
    for warning in check.warnings:
        print(f"note: {warning}")
    print(json.dumps({"velocity_scaling": check.velocity_scaling,
                      "iso_scaling": check.iso_scaling, "joint_scaling": check.joint_scaling,
                      "max_ratio": check.max_ratio,
                      "checked_samples": check.checked_samples}))


if __name__ == "__main__":
    try:
        main()
    except safetymap.SafetyMapError as error:
        sys.exit(f"trajectory_scaling: {error}")
