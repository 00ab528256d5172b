#!/usr/bin/env python3
"""Sends COUNT gzip-compressed RegisterRobot requests to safetymapd on PORT over raw HTTP/2, one
after the other, each a URDF of INFLATED_BYTES spaces packed by gzip into about a thousandth of
that, with `grpc-encoding: gzip`. Prints one line per request, "status=N message=TEXT wire=BYTES"
(the grpc-status the server answered with, and how many bytes of the message were sent before
the answer, within the flow control windows). Stops early at the first request that was not
refused at its headers (UNIMPLEMENTED): the server then read it, and inflated it. Needs Debian's
python3-h2."""
import socket
import struct
import sys
import zlib

import h2.config
import h2.connection
import h2.events

BLOCK = 16 << 20  # spaces packed at once; after a full flush each block packs the same way


def varint(n):
    out = b""
    while True:
        byte = n & 0x7F
        n >>= 7
        if n:
            out += bytes([byte | 0x80])
        else:
            return out + bytes([byte])


def gzip_bomb(inflated_bytes):
    """The gzip stream of a RegisterRobotRequest {name: "bomb", urdf: inflated_bytes spaces}."""
    urdf = inflated_bytes
    message_head = b"\x0a\x04bomb" + b"\x12" + varint(urdf)
    packer = zlib.compressobj(9, zlib.DEFLATED, 31)
    out = [packer.compress(message_head) + packer.flush(zlib.Z_FULL_FLUSH)]
    crc = zlib.crc32(message_head)
    spaces = b" " * BLOCK
    packed = packer.compress(spaces) + packer.flush(zlib.Z_FULL_FLUSH)
    block_crc_input = spaces
    blocks, rest = divmod(urdf, BLOCK)
    for _ in range(blocks):
        out.append(packed)
        crc = zlib.crc32(block_crc_input, crc)
    tail = b" " * rest
    crc = zlib.crc32(tail, crc)
    out.append(packer.compress(tail) + packer.flush(zlib.Z_SYNC_FLUSH))
    # The gzip trailer by hand: the packer's own would hold the CRC of the first block only.
    body = b"".join(out)
    total = len(message_head) + urdf
    raw_end = zlib.compressobj(9, zlib.DEFLATED, -15).flush()  # an empty final deflate block
    return body + raw_end + struct.pack("<II", crc & 0xFFFFFFFF, total & 0xFFFFFFFF)


def send_one(port, framed, token):
    sock = socket.create_connection(("127.0.0.1", port))
    conn = h2.connection.H2Connection(h2.config.H2Configuration(client_side=True))
    conn.initiate_connection()
    stream = conn.get_next_available_stream_id()
    headers = [(":method", "POST"), (":scheme", "http"),
               (":path", "/safetymap.v1.SafetyMap/RegisterRobot"),
               (":authority", "127.0.0.1:%d" % port), ("content-type", "application/grpc"),
               ("te", "trailers"), ("grpc-encoding", "gzip"), ("grpc-accept-encoding", "gzip")]
    if token:
        headers.append(("authorization", "Bearer " + token))
    conn.send_headers(stream, headers)
    sock.sendall(conn.data_to_send())
    sent, status, message, ended = 0, None, "", False
    sock.settimeout(120)
    while not ended:
        while sent < len(framed) and status is None:
            window = min(conn.local_flow_control_window(stream), conn.max_outbound_frame_size)
            if window <= 0:
                break
            chunk = framed[sent:sent + window]
            sent += len(chunk)
            conn.send_data(stream, chunk, end_stream=sent == len(framed))
        sock.sendall(conn.data_to_send())
        data = sock.recv(65536)
        if not data:
            break
        for event in conn.receive_data(data):
            if isinstance(event, (h2.events.ResponseReceived, h2.events.TrailersReceived)):
                for name, value in event.headers:
                    if name == b"grpc-status":
                        status = int(value)
                    elif name == b"grpc-message":
                        message = value.decode()
            elif isinstance(event, (h2.events.StreamEnded, h2.events.StreamReset)):
                ended = True
        sock.sendall(conn.data_to_send())
    sock.close()
    return status, message, sent


def main():
    port, count, inflated_bytes = (int(a) for a in sys.argv[1:4])
    token = sys.argv[4] if len(sys.argv) > 4 else ""
    packed = gzip_bomb(inflated_bytes)
    framed = b"\x01" + struct.pack(">I", len(packed)) + packed  # gRPC framing, compressed
    print("packed=%d inflated=%d" % (len(packed), inflated_bytes), flush=True)
    for _ in range(count):
        status, message, sent = send_one(port, framed, token)
        print("status=%s message=%s wire=%d" % (status, message, sent), flush=True)
        if status != 12:
            break  # not refused at its headers (UNIMPLEMENTED): the server read it, no more


if __name__ == "__main__":
    main()
