"""The installed safetymap package against a real safetymapd: typed results, the same numbers as
the CLI's JSON (exactly: both print or carry the engine's doubles), errors with their status code
and message, tokens."""
import json
import os
import sys
import time

import grpc
import numpy as np
import pytest

import safetymap
from conftest import SAFETYMAPD, SOURCE_DIR, Safetymapd, run_cli

Q = [0.3, 0.8, -1.2, 0.4, 0.9, 0.2]
PAYLOAD = safetymap.Payload(mass_kg=2.0, com_m=(0.05, 0.01, 0.015), inertia_kgm2=(0.2, 0.3, 0.4))
TOOL = safetymap.PointOfInterest("tool", (0.0, 0.0, 0.1))


def test_the_installed_package_is_tested_with_its_generated_stubs():
    from safetymap.v1 import safetymap_pb2
    assert safetymap.__file__.startswith(sys.prefix), safetymap.__file__
    assert os.path.dirname(safetymap_pb2.__file__) == os.path.join(
        os.path.dirname(safetymap.__file__), "v1")
    # The package's version is the project's (CMakeLists.txt, printed by the CLI).
    assert run_cli("--version").stdout.split() == ["safetymap", safetymap.__version__]


def test_health(client):
    assert client.health() == safetymap.Health("serving")
    assert client.health("safetymap.v1.SafetyMap").serving
    with pytest.raises(safetymap.SafetyMapError) as error:
        client.health("no.such.Service")
    assert error.value.code == grpc.StatusCode.NOT_FOUND


def test_robots(client):
    robots = {r.name: r for r in client.robots()}
    assert set(robots) == {"puma560", "panda", "ur5e"}
    puma = robots["puma560"]
    assert (puma.dof, puma.base_link, puma.tip_link) == (6, "base", "flange")
    assert isinstance(puma.velocity_limits, np.ndarray) and puma.velocity_limits.shape == (6,)
    assert np.all(puma.velocity_limits > 0)
    assert np.all(puma.lower_limits < puma.upper_limits)
    assert client.robot("puma560") == puma
    assert client.robot(puma.id) == puma


def test_query_gives_the_numbers_of_local_query_json(client):
    result = client.query("puma560", Q, (1.0, 0.0, 0.0), payload=PAYLOAD, points=[TOOL],
                          regions=["hand_fingers"])
    cli = json.loads(run_cli(
        "local", "query", "--robot", "puma560", "--q", ",".join(map(str, Q)), "--u", "1,0,0",
        "--payload-mass", "2", "--payload-com", "0.05,0.01,0.015", "--payload-inertia",
        "0.2,0.3,0.4,0,0,0", "--poi", "0,0,0.1", "--region", "hand_fingers", "--json").stdout)
    assert len(result.results) == 1
    r = result.results[0]
    np.testing.assert_array_equal(r.joint_positions_rad, cli["q"])
    # Exact equality: the CLI prints 17 significant digits, which round-trip a double.
    assert r.tip.reflected_mass_kg == cli["reflected_mass_kg"]
    assert r.tip.reachable == cli["direction_reachable"]
    assert r.points[0].name == "tool"
    assert r.points[0].reflected_mass_kg == cli["poi_reflected_mass_kg"][0]
    v = r.tip.max_velocity
    for mode in ["omega_zero", "omega_free", "lever_arm", "pseudo_inverse",
                 "worst_case_component"]:
        assert getattr(v, mode).velocity_mps == cli["max_velocity_mps"][mode], mode
        assert (getattr(r.points[0].max_velocity, mode).velocity_mps
                == cli["poi_max_velocity_mps"][0][mode]), mode
    assert v.lever_arm.off_axis_mps == cli["max_velocity_mps"]["lever_arm_off_axis"]
    for mode in ["omega_zero", "omega_free"]:
        velocity = getattr(v, mode)
        assert isinstance(velocity.joint_velocity_radps, np.ndarray)
        np.testing.assert_array_equal(velocity.joint_velocity_radps,
                                      cli["joint_velocity_radps"][mode])
        assert list(velocity.saturated_joints) == cli["saturated_joints"][mode]
        assert velocity.status == "optimal"
    tip_safe, tool_safe = [s for s in cli["safe_velocity"]]
    for point, safe in [(r.tip, tip_safe), (r.points[0], tool_safe)]:
        (s,) = point.safe_velocity
        assert (s.region, s.permitted, s.binding) == (safe["region"], safe["permitted"],
                                                      safe["binding"])
        assert s.v_max_mps == safe["v_max_mps"]
        assert s.force_limit_n == safe["force_limit_n"]
        assert s.allowed_velocity_mps == safe["allowed_velocity_mps"]
        assert s.robot_faster == safe["robot_faster"]
    assert r.method.method == "exact" and r.method.method_mass_kg == cli["reflected_mass_kg"]


def test_a_payload_shape_adds_the_leading_point_of_local_query_json(client):
    payload = safetymap.Payload(mass_kg=2.0, com_m=(0.05, 0.01, 0.015),
                                inertia_kgm2=(0.2, 0.3, 0.4),
                                shape=safetymap.BoxShape((0, 0, 0.05), (0.05, 0.04, 0.06)),
                                leading_contact=safetymap.Contact("sternum", 2.0))
    result = client.query("puma560", Q, (1.0, 0.0, 0.0), payload=payload, regions=["chest"])
    cli = json.loads(run_cli(
        "local", "query", "--robot", "puma560", "--q", ",".join(map(str, Q)), "--u", "1,0,0",
        "--payload-mass", "2", "--payload-com", "0.05,0.01,0.015", "--payload-inertia",
        "0.2,0.3,0.4,0,0,0", "--payload-box", "0,0,0.05,0.05,0.04,0.06", "--payload-contact",
        "sternum:2", "--region", "chest", "--json").stdout)
    leading = result.results[0].leading
    assert leading is not None and leading.name == "leading"
    assert leading.reflected_mass_kg == cli["leading"]["reflected_mass_kg"]
    (safe,) = leading.safe_velocity
    (cli_safe,) = [s for s in cli["safe_velocity"] if s["point"] == "leading"]
    assert (safe.binding, safe.v_max_mps) == (cli_safe["binding"], cli_safe["v_max_mps"])
    assert safe.pressure_force_n == cli_safe["pressure_force_n"]  # the leading contact applied
    with pytest.raises(ValueError, match="payload.leading_contact is the contact of the shape's "
                                         "leading point; give a shape too"):
        safetymap.Payload(mass_kg=1.0, leading_contact=safetymap.Contact("sternum", 2.0)).to_pb()


def test_a_batch_answers_in_order(client):
    batch = np.array([Q, [0.0, 0.5, -0.5, 0.0, 0.7, 0.0]])
    result = client.query("puma560", batch, (0.0, 1.0, 0.0))
    assert [list(c.joint_positions_rad) for c in result.results] == batch.tolist()
    single = client.query("puma560", batch[1], (0.0, 1.0, 0.0)).results[0]
    assert single.tip.reflected_mass_kg == result.results[1].tip.reflected_mass_kg


def test_errors_carry_the_status_code_and_the_servers_message(client):
    with pytest.raises(safetymap.SafetyMapError) as error:
        client.query("no_such_robot", Q, (1.0, 0.0, 0.0))
    assert error.value.code == grpc.StatusCode.NOT_FOUND
    assert "robot 'no_such_robot' does not exist" in error.value.message
    assert str(error.value) == "NOT_FOUND: " + error.value.message

    with pytest.raises(safetymap.SafetyMapError) as error:
        client.query("puma560", Q[:5], (1.0, 0.0, 0.0))
    assert error.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "configurations[0]" in error.value.message and "6" in error.value.message

    with pytest.raises(safetymap.SafetyMapError) as error:
        client.query("puma560", Q, (1.0, 0.0, 0.0), regions=["elbow"])
    assert error.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "'elbow'" in error.value.message and "hand_fingers" in error.value.message

    with pytest.raises(safetymap.SafetyMapError) as error:
        client.update_payload(987654, PAYLOAD)
    assert error.value.code == grpc.StatusCode.NOT_FOUND
    assert "987654" in error.value.message


def test_bad_arguments_are_refused_before_any_call(server):
    with pytest.raises(ValueError, match="token: not a bearer token"):
        safetymap.Client(server.address, token="two words")
    with pytest.raises(ValueError, match="timeout: -1"):
        safetymap.Client(server.address, timeout=-1)
    with safetymap.Client(server.address) as c:
        with pytest.raises(ValueError, match="contact: 'sideways'"):
            c.query("puma560", Q, (1, 0, 0), contact="sideways")
        with pytest.raises(ValueError, match="direction: .* 3 components"):
            c.query("puma560", Q, (1, 0))
        with pytest.raises(ValueError, match="method: 'newton' must be one of"):
            c.query("puma560", Q, (1, 0, 0), method="newton")


def test_build_map_progress_and_payload_on_the_map(client):
    seen = []
    built = client.build_map("puma560", samples=500, seed=3, on_progress=seen.append)
    assert built.map.sample_count == 500 and built.map.cuboid_count > 0
    assert seen and all(p.phase == "sampling" for p in seen)
    assert [p.fraction for p in seen] == sorted(p.fraction for p in seen)
    again = client.build_map("puma560", samples=500, seed=3)
    assert again.from_cache and again.map == built.map

    update = client.update_payload(built.map.map_id, PAYLOAD, points=[TOOL], cuboids=[0],
                                   regions=["hand_fingers"], velocities=True, series_limit=10000)
    assert update.mass_matrix_evaluations == 0
    assert len(update.cells) == 6  # the six default directions of cuboid 0
    for cell in update.cells:
        assert cell.cuboid_id == 0
        tip, tool = cell.points
        assert (tip.name, tool.name) == ("tip", "tool")
        assert tip.sample_mass_kg.shape == (cell.count,)
        assert tip.reflected_mass_kg.min == tip.sample_mass_kg.min()
        assert tip.reflected_mass_kg.max == tip.sample_mass_kg.max()
        assert tip.omega_free_mps is not None
        assert tip.regions[0].region == "hand_fingers"


def test_a_progress_callback_that_raises_ends_the_build_call(client):
    class Stop(Exception):
        pass

    def stop(progress):
        raise Stop()

    with pytest.raises(Stop):
        client.build_map("puma560", samples=5000, seed=11, on_progress=stop)
    assert client.health().serving  # the client goes on


def test_tokens(tmp_path):
    admin, reader = "admin-" + "a" * 32, "reader-" + "b" * 32
    tokens = tmp_path / "tokens"
    tokens.write_text(f"admin {admin}\nreader {reader}\n")
    tokens.chmod(0o600)
    with Safetymapd(SAFETYMAPD, str(tmp_path), ["--tokens-file", str(tokens)]) as server:
        with safetymap.Client(server.address) as anonymous:
            with pytest.raises(safetymap.SafetyMapError) as error:
                anonymous.robots()
            assert error.value.code == grpc.StatusCode.UNAUTHENTICATED
            assert "missing credentials" in error.value.message
        with safetymap.Client(server.address, token=reader) as c:
            assert len(c.robots()) == 3
            with pytest.raises(safetymap.SafetyMapError) as error:
                c.build_map("puma560", samples=100)
            assert error.value.code == grpc.StatusCode.PERMISSION_DENIED
            assert "BuildMap needs the admin role" in error.value.message
        with safetymap.Client(server.address, token=admin) as c:
            assert c.build_map("puma560", samples=100).map.sample_count == 100


def test_the_example_client_runs_on_the_installed_package(server):
    import subprocess
    out = subprocess.run([sys.executable, os.path.join(SOURCE_DIR, "client", "python",
                                                       "safetymap_example.py"),
                          "--server", server.address, "--samples", "500"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, check=True)
    summary = json.loads(out.stdout.splitlines()[-1])
    with safetymap.Client(server.address) as c:
        r = c.query("puma560", Q, (1.0, 0.0, 0.0), payload=PAYLOAD, points=[TOOL],
                    regions=["hand_fingers"]).results[0]
    assert summary["tip_reflected_mass_kg"] == r.tip.reflected_mass_kg
    assert summary["hand_safe_velocity_mps"] == r.tip.safe_velocity[0].v_max_mps


TRAJECTORY_CSV = os.path.join(SOURCE_DIR, "examples", "trajectories", "ur5e_sweep.csv")


def test_check_trajectory_gives_the_velocity_scaling_factor(client):
    t, q = safetymap.read_trajectory_csv(TRAJECTORY_CSV)
    assert t.shape == (11,) and q.shape == (11, 6)
    check = client.check_trajectory("ur5e", t, q, regions=["hand_fingers"], resolution=4,
                                    detail="every_sample")
    assert [p.name for p in check.points] == ["tip"]
    assert check.checked_samples == len(check.samples) == 10 * (4 + 2)
    # Re-checked between the samples: every checked sample is among the re-check's.
    assert check.verified_samples > check.checked_samples
    assert check.verified_max_ratio >= check.max_ratio
    assert check.verified_joint_velocity_ratio >= check.joint_velocity_ratio
    # The factor is min(1, 1 / the largest ratio over every sample and point), exactly.
    ratios = [p.ratio for s in check.samples for p in s.points]
    assert max(ratios) == check.max_ratio > 1  # this file is too fast for the hand
    assert check.iso_scaling == min(1.0, 1.0 / check.max_ratio)
    assert check.velocity_scaling == min(check.iso_scaling, check.joint_scaling)
    at = check.limiting
    assert (at.point, at.region, at.binding) == ("tip", "hand_fingers", "force")
    assert at.speed_mps / at.permitted_mps == check.max_ratio

    # The binding sample's mass and permitted speed are QueryPoint's along its direction
    # (relative 1e-12: the query normalises the direction again).
    (sample,) = [s for s in check.samples if (s.segment, s.step) == (at.segment, at.step)]
    tip = sample.points[0]
    assert isinstance(tip.direction, np.ndarray) and tip.direction.shape == (3,)
    assert tip.speed_mps == at.speed_mps
    r = client.query("ur5e", sample.joint_positions_rad, tip.direction,
                     regions=["hand_fingers"]).results[0]
    assert r.tip.reflected_mass_kg == pytest.approx(tip.reflected_mass_kg, rel=1e-12)
    assert r.tip.safe_velocity[0].v_max_mps == pytest.approx(tip.permitted_mps, rel=1e-12)

    # Slowed down uniformly by the factor, the trajectory just meets the limit: every joint
    # velocity is scaled by iso_scaling, the masses and directions stay (relative 1e-12: the
    # new time stamps are rounded).
    slowed = client.check_trajectory("ur5e", t[0] + (t - t[0]) / check.iso_scaling, q,
                                     regions=["hand_fingers"], resolution=4, detail="summary")
    assert slowed.max_ratio == pytest.approx(1.0, rel=1e-12)
    assert slowed.samples == ()
    # The retimed trajectory keeps the path and is within every limit.
    assert check.retimed.converged and check.retimed.max_ratio <= 1.0
    np.testing.assert_array_equal(check.retimed.joint_positions_rad, q)
    assert check.retimed.t_s[-1] - t[-1] == pytest.approx(check.retimed.added_time_s,
                                                           rel=1e-9)
    assert any("joint velocities from the time stamps" in w for w in check.warnings)


def test_check_trajectory_gives_the_numbers_of_local_check_trajectory_json(client):
    t, q = safetymap.read_trajectory_csv(TRAJECTORY_CSV)
    check = client.check_trajectory("ur5e", t, q, regions=["hand_fingers"], resolution=4)
    cli = json.loads(run_cli("local", "check-trajectory", "--robot", "ur5e", "--trajectory",
                             TRAJECTORY_CSV, "--resolution", "4", "--region", "hand_fingers",
                             "--json").stdout)
    # Exact equality: the CLI's JSON carries the engine's doubles in round-trip form.
    assert check.iso_scaling == cli["iso_scaling"]
    assert check.max_ratio == cli["max_ratio"]
    assert check.verified_max_ratio == cli["verified_max_ratio"]
    assert check.retimed.verified_max_ratio == cli["retimed"]["verified_max_ratio"]
    assert check.retimed.holds_between_samples == cli["retimed"].get("holds_between_samples",
                                                                     False)
    assert check.joint_scaling == cli["joint_scaling"]
    assert check.checked_samples == cli["checked_samples"]
    assert check.limiting.t_s == cli["limiting"]["t_s"]
    assert check.limiting.speed_mps == cli["limiting"]["speed_mps"]
    assert [[p.ratio for p in s.points] for s in check.samples] == [
        [p["ratio"] for p in s["points"]] for s in cli["samples"]]
    np.testing.assert_array_equal(check.retimed.t_s, [w["t_s"] for w in
                                                      cli["retimed"]["waypoints"]])


def test_check_trajectory_errors_name_the_field(client):
    t, q = safetymap.read_trajectory_csv(TRAJECTORY_CSV)
    cases = [
        ((t[:1], q[:1], ["hand_fingers"]), "waypoints has 1 waypoint; a trajectory needs at "
                                           "least 2"),
        ((t, q, []), "regions is empty"),
        ((t[::-1].copy(), q, ["hand_fingers"]), "waypoints[1].t_s = 0.72 is not after "
                                                "waypoints[0].t_s = 0.8"),
        ((t, q[:, :5], ["hand_fingers"]), "waypoints[0].q has 5 values but the robot has 6 "
                                          "joints"),
        ((t, q, ["elbow"]), "unknown body region 'elbow'"),
    ]
    for (times, positions, regions), message in cases:
        with pytest.raises(safetymap.SafetyMapError) as error:
            client.check_trajectory("ur5e", times, positions, regions=regions)
        assert error.value.code == grpc.StatusCode.INVALID_ARGUMENT, message
        assert message in error.value.message
    with pytest.raises(ValueError, match=r"q: shape \(11, 6\) must be \(len\(t\), joints\)"):
        client.check_trajectory("ur5e", t[:5], q, regions=["hand_fingers"])
    with pytest.raises(ValueError, match="detail: 'all'"):
        client.check_trajectory("ur5e", t, q, regions=["hand_fingers"], detail="all")


def test_read_trajectory_csv_names_the_bad_line(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,q1,q2\n0,0.1,0.2\n0.1,0.2\n")
    with pytest.raises(ValueError, match=r"bad.csv:3: '0.1,0.2' has 1 joint positions, the "
                                         r"first row 2"):
        safetymap.read_trajectory_csv(str(bad))
    bad.write_text("0,0.1\n0.1,x\n")
    with pytest.raises(ValueError, match=r"bad.csv:2: '0.1,x' is not a row of numbers"):
        safetymap.read_trajectory_csv(str(bad))


def test_the_trajectory_example_prints_the_scaling_factor(client, server):
    import subprocess
    out = subprocess.run([sys.executable, os.path.join(SOURCE_DIR, "client", "python",
                                                       "trajectory_scaling.py"),
                          TRAJECTORY_CSV, "--robot", "ur5e", "--server", server.address],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, check=True)
    summary = json.loads(out.stdout.splitlines()[-1])
    t, q = safetymap.read_trajectory_csv(TRAJECTORY_CSV)
    check = client.check_trajectory("ur5e", t, q, regions=["hand_fingers"], resolution=4)
    assert summary["velocity_scaling"] == check.velocity_scaling
    assert summary["iso_scaling"] == check.iso_scaling < 1
    assert f"velocity scaling factor: {check.velocity_scaling:.6f}" in out.stdout
    assert "binding at t = 0.4800 s: tip on hand_fingers" in out.stdout


def make_certificates(directory):
    """A CA and a server certificate for 127.0.0.1 signed by it (as
    tests/server/test_certificates.hpp makes them); False without openssl."""
    import shutil
    import subprocess
    if shutil.which("openssl") is None:
        return False
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    (directory / "san.ext").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost")
    for command in [
            ["openssl", "req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.pem", "-days", "1",
             "-subj", "/CN=test-ca"],
            ["openssl", "req", *ec, "-keyout", "server.key", "-out", "server.csr", "-subj",
             "/CN=localhost"],
            ["openssl", "x509", "-req", "-in", "server.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
             "-CAcreateserial", "-out", "server.pem", "-days", "1", "-extfile", "san.ext"]]:
        if subprocess.run(command, cwd=directory, capture_output=True).returncode != 0:
            return False
    return True


def test_tls_with_a_private_ca(tmp_path):
    if not make_certificates(tmp_path):
        pytest.skip("openssl is not available")
    flags = ["--tls-cert", str(tmp_path / "server.pem"), "--tls-key", str(tmp_path / "server.key")]
    # The harness's own health probe is plain text, so wait for the port file only.
    server = Safetymapd(SAFETYMAPD, str(tmp_path), flags)
    server.wait_for_health = False
    with server:
        tls = safetymap.Tls.from_files(ca=str(tmp_path / "ca.pem"))
        with safetymap.Client(server.address, tls=tls, timeout=30) as c:
            until = time.monotonic() + 30
            while not c.health().serving and time.monotonic() < until:  # the port is open
                time.sleep(0.02)
            assert c.health().serving
            assert {r.name for r in c.robots()} == {"puma560", "panda", "ur5e"}
        with safetymap.Client(server.address, timeout=30) as plain:
            with pytest.raises(safetymap.SafetyMapError) as error:
                plain.robots()
            assert error.value.code == grpc.StatusCode.UNAVAILABLE
    with pytest.raises(ValueError, match="tls: give certificate_chain and private_key together"):
        safetymap.Client("127.0.0.1:1", tls=safetymap.Tls(certificate_chain=b"x"))


def puma_states(count):
    """Smooth PUMA 560 states within its joint limits, some faster than its velocity limits,
    the fourth standing still."""
    states = []
    for k in range(count):
        angle = 0.37 * k + 2 * np.pi * np.arange(6) / 6
        q = np.array([0.0, 1.57, -1.57, 0.0, 0.0, 0.0]) + 0.4 * np.sin(angle)
        qd = np.zeros(6) if k == 3 else 2.0 * np.cos(angle)
        states.append((q, qd))
    return states


def test_speed_limits_are_the_raw_stubs_replies(client):
    states = puma_states(25)
    limits = list(client.speed_limits("puma560", states, regions=["chest", "hand_fingers"],
                                      payload=PAYLOAD, points=[TOOL]))
    from safetymap.types import payload_pb
    from safetymap.v1 import safetymap_pb2 as pb
    setup = pb.SpeedLimitSetup(robot="puma560", regions=["chest", "hand_fingers"])
    setup.payload.CopyFrom(payload_pb(PAYLOAD))
    setup.points.append(safetymap.TrajectoryPoint(TOOL).to_pb())
    requests = []
    for k, (q, qd) in enumerate(states):
        m = pb.SpeedLimitRequest(
            sequence=k + 1, joint_positions_rad=q, joint_velocities_radps=qd)
        if k == 0:
            m.setup.CopyFrom(setup)
        requests.append(m)
    raw = list(client.stub.StreamSpeedLimit(iter(requests), timeout=60))
    assert len(limits) == len(raw) == len(states)
    for got, want in zip(limits, raw):
        assert got.sequence == want.sequence
        assert got.scaling == want.scaling and got.max_ratio == want.max_ratio
        assert got.joint_scaling == want.joint_scaling
        assert got.velocity_scaling == min(want.scaling, want.joint_scaling)
        if want.HasField("limiting"):
            at = want.limiting
            assert (got.limiting.point, got.limiting.region, got.limiting.speed_mps,
                    got.limiting.permitted_mps) == (at.point, at.region, at.speed_mps,
                                                    at.permitted_mps)
        else:
            assert got.limiting is None
        assert [p.name for p in got.points] == [p.name for p in want.points]
        assert got.warnings == tuple(want.warnings)
    assert [p.name for p in limits[0].points] == ["tip", "tool"]
    assert limits[3].limiting is None  # standing still
    assert any(s.scaling < 1 for s in limits)  # the states do reach the limit


def test_speed_limits_follow_a_generator_and_stop_when_the_loop_does(client):
    sent = []

    def controller():  # the robot's state each cycle, for as long as the loop asks
        for q, qd in puma_states(1000):
            sent.append(q)
            yield q, qd

    seen = 0
    for limit in client.speed_limits("puma560", controller(), regions="hand_fingers"):
        seen += 1
        assert limit.sequence == seen
        if seen == 5:
            break  # cancels the stream
    assert seen == 5 and len(sent) < 1000
    assert client.health().serving


def test_speed_limits_errors_name_the_state_and_the_field(client):
    states = puma_states(4)
    states[2] = (states[2][0][:5], states[2][1])
    replies = []
    with pytest.raises(safetymap.SafetyMapError) as error:
        for limit in client.speed_limits("puma560", states, regions="hand_fingers"):
            replies.append(limit)
    assert error.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "message 2: joint_positions_rad" in error.value.message
    assert len(replies) == 2
    with pytest.raises(safetymap.SafetyMapError) as error:
        list(client.speed_limits("no_such_robot", puma_states(1), regions="hand_fingers"))
    assert error.value.code == grpc.StatusCode.NOT_FOUND
    # A state that is not (q, qd): the states before it are answered, then ValueError.
    replies = []
    with pytest.raises(ValueError, match=r"states\[1\]: .*each state is \(q, qd\)"):
        for limit in client.speed_limits("puma560", [puma_states(1)[0], "q"],
                                         regions="hand_fingers"):
            replies.append(limit)
    assert len(replies) == 1


def test_time_optimal_timing_gives_the_numbers_of_local_check_trajectory_json(client):
    t, q = safetymap.read_trajectory_csv(TRAJECTORY_CSV)
    check = client.check_trajectory("ur5e", t, q, regions=["hand_fingers"], time_optimal=True,
                                    acceleration_limits=5.0, grid_points=200,
                                    output_period_s=0.01)
    timing = check.time_optimal
    assert timing is not None and check.samples == ()
    cli = json.loads(run_cli("local", "check-trajectory", "--robot", "ur5e", "--trajectory",
                             TRAJECTORY_CSV, "--region", "hand_fingers", "--time-optimal",
                             "--grid", "200", "--period", "0.01", "--acceleration-limits",
                             "5,5,5,5,5,5", "--json").stdout)["time_optimal"]
    # Exact equality: the CLI's JSON carries the engine's doubles in round-trip form.
    assert timing.duration_s == cli["duration_s"]
    assert timing.verified_max_ratio == cli["verified_max_ratio"]
    assert timing.verified_joint_acceleration_ratio == cli["verified_joint_acceleration_ratio"]
    assert timing.converged and timing.verified_max_ratio <= 1 + 1e-9
    assert timing.verified_joint_velocity_ratio <= 1 + 1e-9
    assert timing.verified_joint_acceleration_ratio <= 1 + 1e-9
    # The grid starts and ends at rest; the samples every 0.01 s and at the end.
    assert timing.grid_s.shape == (201,) and timing.grid_sdot[0] == timing.grid_sdot[-1] == 0
    k = timing.t_s.shape[0]
    assert timing.joint_positions_rad.shape == timing.joint_accelerations_radps2.shape == (k, 6)
    assert timing.t_s[-1] - timing.t_s[0] == pytest.approx(timing.duration_s, rel=1e-12)
    np.testing.assert_allclose(timing.joint_positions_rad[0], q[0], atol=1e-12)
    np.testing.assert_allclose(timing.joint_positions_rad[-1], q[-1], atol=1e-12)
    assert {s.limit for s in timing.limiting} <= {"joint_velocity", "joint_acceleration",
                                                  "point_speed"}
    # The same limits by name and in joint order give the same timing, bit for bit.
    names = [j.name for j in client.robot("ur5e").joints]
    for limits in ({name: 5.0 for name in names}, [5.0] * 6):
        again = client.check_trajectory("ur5e", t, q, regions=["hand_fingers"],
                                        time_optimal=True, acceleration_limits=limits,
                                        grid_points=200, output_period_s=0.01).time_optimal
        assert again.duration_s == timing.duration_s


def test_time_optimal_errors_name_the_field(client):
    t, q = safetymap.read_trajectory_csv(TRAJECTORY_CSV)
    with pytest.raises(safetymap.SafetyMapError) as error:
        client.check_trajectory("ur5e", t, q, regions=["hand_fingers"], time_optimal=True)
    assert error.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "TIME_OPTIMAL needs an acceleration limit for every joint" in error.value.message
    assert "'shoulder_pan_joint'" in error.value.message
    with pytest.raises(ValueError, match="apply to time_optimal=True only"):
        client.check_trajectory("ur5e", t, q, regions=["hand_fingers"], acceleration_limits=5.0)
