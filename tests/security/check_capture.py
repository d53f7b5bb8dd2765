#!/usr/bin/env python3
"""Searches a packet capture for the payloads of recorded samples.

    check_capture.py MCAP PCAP present|absent TOPIC...

MCAP is the run's recording (plant_sim's run.mcap, chunks stored or zstd-compressed: the ROS 2 CDR bytes of every message it
published and received, the same bytes as the serialized payload of the DDS DATA submessage),
PCAP the tcpdump capture of the run's datagrams (lo of the private namespace). For each TOPIC,
up to 300 recorded messages (spread over the run) are searched for, whole, in the capture's bytes.

`present` (the plain control): every TOPIC has samples found in the capture, which shows that the
method finds plaintext payloads. `absent` (the secured run): no sample of any TOPIC is found.
Both: the capture holds RTPS datagrams (at least 1000), so an empty capture cannot pass.
Prints one line per topic: found / searched. Exit status 0 when the expectation holds.
"""
import struct
import subprocess
import sys


def decompress(comp, blob, size):
    """A chunk's records: stored as is, or zstd (the `zstd` command; scripts/setup.sh)."""
    if comp == "":
        return blob
    if comp == "zstd":
        out = subprocess.run(["zstd", "-dc"], input=blob, capture_output=True, check=True).stdout
        assert len(out) == size, f"zstd chunk: {len(out)} bytes, expected {size}"
        return out
    raise AssertionError(f"chunk compression {comp!r} not supported")


def mcap_messages(path):
    """(topic, data) of every Message record, chunks (uncompressed) included."""
    data = open(path, "rb").read()
    magic = b"\x89MCAP0\r\n"
    assert data[:8] == magic, f"{path}: not an MCAP file"
    channels = {}
    out = []

    def string(b, o):
        n = struct.unpack_from("<I", b, o)[0]
        return b[o + 4:o + 4 + n].decode(), o + 4 + n

    def records(b, o, end):
        while o + 9 <= end:
            op = b[o]
            ln = struct.unpack_from("<Q", b, o + 1)[0]
            body = o + 9
            if op == 0x04:  # Channel
                cid = struct.unpack_from("<H", b, body)[0]
                topic, _ = string(b, body + 4)
                channels[cid] = topic
            elif op == 0x05:  # Message
                cid = struct.unpack_from("<H", b, body)[0]
                out.append((cid, b[body + 22:body + ln]))
            elif op == 0x06:  # Chunk
                size = struct.unpack_from("<Q", b, body + 16)[0]
                p = body + 24 + 4
                comp, p = string(b, p)
                rl = struct.unpack_from("<Q", b, p)[0]
                inner = decompress(comp, b[p + 8:p + 8 + rl], size)
                records(inner, 0, len(inner))
            o = body + ln

    records(data, 8, len(data) - 8)
    return [(channels.get(c, "?"), d) for c, d in out]


def main():
    mcap, pcap, expect, topics = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
    assert expect in ("present", "absent") and topics, __doc__
    cap = open(pcap, "rb").read()
    rtps = cap.count(b"RTPS\x02")
    msgs = mcap_messages(mcap)
    ok = True
    print(f"check_capture: {pcap}: {len(cap)} bytes, {rtps} RTPS datagrams; {mcap}: {len(msgs)} messages")
    if rtps < 1000:
        print(f"check_capture: FAIL: only {rtps} RTPS datagrams captured")
        ok = False
    for t in topics:
        # a needle of a few bytes (a /clock sample is 12) would match by chance
        samples = [d for (tt, d) in msgs if tt == t and len(d) >= 40]
        if not samples:
            print(f"check_capture: FAIL: no recorded message of 40 bytes or more on {t}")
            ok = False
            continue
        step = max(1, len(samples) // 300)
        picked = samples[::step][:300]
        found = sum(1 for d in picked if d in cap)
        size = len(picked[0])
        print(f"check_capture: {t}: {found} of {len(picked)} recorded samples ({size} bytes each) found in the capture")
        if expect == "present" and found == 0:
            print(f"check_capture: FAIL: the plain control finds no sample of {t}: the method is broken")
            ok = False
        if expect == "absent" and found != 0:
            print(f"check_capture: FAIL: {found} plaintext samples of {t} in the secured capture")
            ok = False
    print("check_capture: " + ("OK" if ok else "FAILED") + f" ({expect})")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
