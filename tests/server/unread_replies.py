#!/usr/bin/env python3
"""A client that never reads: opens CONNECTIONS HTTP/2 connections to safetymapd on PORT, sends
STREAMS GetMap calls on each (map MAP_ID, every cuboid with its sample series), and never reads
a byte of the replies. Prints "sent" once everything is written, then holds the connections
until its standard input closes. Needs Debian's python3-h2 and the generated stubs on
PYTHONPATH."""
import socket
import struct
import sys

import h2.config
import h2.connection

from safetymap.v1 import safetymap_pb2


def main():
    port, map_id, connections, streams = (int(a) for a in sys.argv[1:5])
    request = safetymap_pb2.GetMapRequest()
    request.map.map_id = map_id
    request.series_limit = 2000000
    body = request.SerializeToString()
    message = b"\x00" + struct.pack(">I", len(body)) + body  # gRPC framing, uncompressed
    held = []
    for _ in range(connections):
        sock = socket.create_connection(("127.0.0.1", port))
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        conn = h2.connection.H2Connection(h2.config.H2Configuration(client_side=True))
        conn.initiate_connection()
        for _ in range(streams):
            stream = conn.get_next_available_stream_id()
            conn.send_headers(stream, [(":method", "POST"), (":scheme", "http"),
                                       (":path", "/safetymap.v1.SafetyMap/GetMap"),
                                       (":authority", "127.0.0.1:%d" % port),
                                       ("content-type", "application/grpc"), ("te", "trailers")])
            conn.send_data(stream, message, end_stream=True)
        sock.sendall(conn.data_to_send())
        held.append(sock)
    print("sent", flush=True)
    sys.stdin.read()
    for sock in held:
        sock.close()


if __name__ == "__main__":
    main()
