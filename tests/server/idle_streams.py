#!/usr/bin/env python3
"""Idle streams: opens CONNECTIONS HTTP/2 connections to safetymapd on PORT and STREAMS
StreamSpeedLimit calls on each, sending their headers only (with TOKEN as the bearer token when
given), never a message. Prints "sent" once everything is written, then reads what the server
answers until its standard input closes (and a second after), and prints how the streams ended:
one line "ended STATUS COUNT MESSAGE" per grpc-status and message, then "open N" for the streams
the server still held. Needs Debian's python3-h2."""
import select
import socket
import sys

import h2.config
import h2.connection
import h2.events


def main():
    port, connections, streams = (int(a) for a in sys.argv[1:4])
    token = sys.argv[4] if len(sys.argv) > 4 else ""
    held = []
    for _ in range(connections):
        sock = socket.create_connection(("127.0.0.1", port))
        conn = h2.connection.H2Connection(h2.config.H2Configuration(client_side=True))
        conn.initiate_connection()
        for _ in range(streams):
            headers = [(":method", "POST"), (":scheme", "http"),
                       (":path", "/safetymap.v1.SafetyMap/StreamSpeedLimit"),
                       (":authority", "127.0.0.1:%d" % port),
                       ("content-type", "application/grpc"), ("te", "trailers")]
            if token:
                headers.append(("authorization", "Bearer " + token))
            conn.send_headers(conn.get_next_available_stream_id(), headers)
        sock.sendall(conn.data_to_send())
        held.append((sock, conn))
    print("sent", flush=True)
    ended = {}  # (status, message) -> count
    statuses = {}  # (connection, stream id) -> (status, message)
    done = set()  # (connection, stream id) of the streams that ended
    by_socket = {sock: (index, conn) for index, (sock, conn) in enumerate(held)}
    closing = False
    while True:
        # Once standard input has closed, what the server sent before is still read, until
        # nothing more comes for a second.
        inputs = [s for s, _ in held] + ([] if closing else [sys.stdin])
        readable, _, _ = select.select(inputs, [], [], 1.0 if closing else None)
        if not readable:
            break
        if sys.stdin in readable and not sys.stdin.readline():
            closing = True
        for sock in readable:
            if sock is sys.stdin:
                continue
            index, conn = by_socket[sock]
            data = sock.recv(65536)
            if not data:
                continue
            for event in conn.receive_data(data):
                key = (index, getattr(event, "stream_id", 0))
                if isinstance(event, (h2.events.ResponseReceived, h2.events.TrailersReceived)):
                    status, message = statuses.get(key, ("-", ""))
                    for name, value in event.headers:
                        if name == b"grpc-status":
                            status = value.decode()
                        elif name == b"grpc-message":
                            message = value.decode()
                    statuses[key] = (status, message)
                elif isinstance(event, (h2.events.StreamEnded, h2.events.StreamReset)):
                    if key in done:
                        continue  # a reset after the trailers
                    done.add(key)
                    outcome = statuses.get(key, ("reset", ""))
                    ended[outcome] = ended.get(outcome, 0) + 1
            sock.sendall(conn.data_to_send())
    total = 0
    for (status, message), count in sorted(ended.items()):
        print("ended %s %d %s" % (status, count, message))
        total += count
    print("open %d" % (connections * streams - total), flush=True)
    for sock, _ in held:
        sock.close()


if __name__ == "__main__":
    main()
