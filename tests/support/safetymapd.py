"""Starts the real safetymapd for the Python-driven tests (the install test, the Python client's
pytest suite), as tests/server/server_harness.hpp does for the C++ ones: a free loopback port,
a database in a given directory, health SERVING before use, SIGTERM at the end."""
import os
import signal
import subprocess
import time

import grpc

HEALTH_CHECK = "/grpc.health.v1.Health/Check"
SERVING = 1


def health_status(address, timeout=1.0):
    """grpc.health.v1 status of the whole server (0 when the call fails). The messages are
    tiny, so they are encoded by hand: an empty request, and a reply whose field 1 is the
    status."""
    try:
        with grpc.insecure_channel(address) as channel:
            reply = channel.unary_unary(HEALTH_CHECK)(b"", timeout=timeout)
    except grpc.RpcError:
        return 0
    return reply[1] if len(reply) >= 2 and reply[0] == 0x08 else 0


class Safetymapd:
    """with Safetymapd(binary, directory) as server: ... server.address ..."""

    def __init__(self, binary, directory, extra=(), db_name="safetymap.db"):
        self.binary = binary
        self.directory = directory
        self.extra = list(extra)
        self.db = os.path.join(directory, db_name)
        self.log_path = os.path.join(directory, "safetymapd.log")
        self.port_file = os.path.join(directory, "port")
        self.process = None
        self.address = None
        self.wait_for_health = True  # False: the port file is enough (a TLS-only server)

    def log(self):
        with open(self.log_path, encoding="utf-8", errors="replace") as f:
            return f.read()

    def __enter__(self):
        os.makedirs(self.directory, exist_ok=True)
        if os.path.exists(self.port_file):
            os.remove(self.port_file)
        with open(self.log_path, "w") as log:
            self.process = subprocess.Popen(
                [self.binary, "--listen", "127.0.0.1:0", "--db", self.db, "--port-file",
                 self.port_file] + self.extra,
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=log)
        until = time.monotonic() + 30
        while self.address is None or (self.wait_for_health and
                                       health_status(self.address) != SERVING):
            if self.process.poll() is not None or time.monotonic() > until:
                self.stop()
                raise RuntimeError("safetymapd did not start serving; log:\n" + self.log())
            if self.address is None and os.path.exists(self.port_file):
                with open(self.port_file) as f:
                    port = f.read().strip()
                if port:
                    self.address = "127.0.0.1:" + port
            time.sleep(0.01)
        return self

    def stop(self):
        if self.process is None or self.process.poll() is not None:
            return
        self.process.send_signal(signal.SIGTERM)
        try:
            self.process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout=10)

    def __exit__(self, *exc):
        self.stop()
        return False
