"""The whole arm's robot data through the Python client against a real safetymapd (issue #26):
registered with capsules and link regions, read back from GetRobot with the URDF's collision
primitives, the same as the CLI's robots --json; bad input names the link and the field."""
import json
import os

import grpc
import pytest

import safetymap
from conftest import SOURCE_DIR, run_cli

IIWA = os.path.join(SOURCE_DIR, "tests", "fixtures", "iiwa14_primitive_collision.urdf")


def read(path):
    with open(path, encoding="utf-8") as f:
        return f.read()


def test_register_with_capsules_and_regions_and_read_back_the_shapes(client, server):
    capsule = safetymap.LinkCapsule("iiwa_link_6", 0.06, (0, 0, 0, 0, 0.081, 0))
    robot = client.register_robot("iiwa_py", read(IIWA), link_capsules=[capsule],
                                  link_regions={"iiwa_link_2": ["chest"]})
    assert robot == client.robot("iiwa_py") == client.robot(robot.id)
    assert robot.link_capsules == (safetymap.LinkCapsule("iiwa_link_6", 0.06,
                                                         (0.0, 0.0, 0.0, 0.0, 0.081, 0.0)),)
    assert robot.link_regions == (safetymap.LinkRegions("iiwa_link_2", ("chest",)),)
    # The public URDF's five cylinders on links 1 to 5 (link 0 does not move), then the capsule.
    kinds = [(s.link, s.name, s.kind, s.source) for s in robot.link_shapes]
    assert kinds == [(f"iiwa_link_{k}", "cylinder0", "cylinder", "urdf_collision")
                     for k in range(1, 6)] + [("iiwa_link_6", "capsule0", "capsule",
                                               "link_capsule")]
    cylinder = robot.link_shapes[1]
    assert (cylinder.radius_m, cylinder.length_m, cylinder.origin_m[1]) == (0.101, 0.29, 0.056)
    assert robot.link_shapes[5].segment_m == (0.0, 0.0, 0.0, 0.0, 0.081, 0.0)
    assert robot.link_shapes[5].radius_m == 0.06
    # The CLI's view of the same stored robot.
    cli = json.loads(run_cli("robots", "--robot", "iiwa_py", "--json", "--server",
                             server.address).stdout.splitlines()[0])
    shapes = cli.get("link_shapes") or cli["robot"]["link_shapes"]
    assert [(s["link"], s["name"], s["kind"], s["source"]) for s in shapes] == kinds
    assert [s.get("radius_m", 0.0) for s in shapes] == [s.radius_m for s in robot.link_shapes]
    # A capsule without its segment: from the link's origin to its one child joint's.
    plain = client.register_robot("iiwa_py_default", read(IIWA),
                                  link_capsules=[safetymap.LinkCapsule("iiwa_link_3", 0.07)])
    assert plain.link_capsules == (safetymap.LinkCapsule("iiwa_link_3", 0.07, None),)
    assert plain.link_shapes[-1].kind == "capsule"
    assert len(plain.link_shapes[-1].segment_m) == 6


def test_bad_link_options_name_the_link_and_the_field(client):
    with pytest.raises(safetymap.SafetyMapError) as error:
        client.register_robot("iiwa_bad", read(IIWA),
                              link_capsules=[safetymap.LinkCapsule("no_such_link", 0.05)])
    assert error.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "no_such_link" in error.value.message
    with pytest.raises(safetymap.SafetyMapError) as error:
        client.register_robot("iiwa_bad", read(IIWA), link_regions={"iiwa_link_2": ["elbowz"]})
    assert "iiwa_link_2" in error.value.message and "elbowz" in error.value.message
    with pytest.raises(ValueError, match="segment_m has 2 values"):
        client.register_robot("iiwa_bad", read(IIWA),
                              link_capsules=[safetymap.LinkCapsule("iiwa_link_3", 0.05, (1, 2))])
