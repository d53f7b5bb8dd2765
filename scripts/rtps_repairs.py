#!/usr/bin/env python3
"""Where the time of a lost RTPS datagram goes, from a packet capture on `lo`.

    scripts/rtps_repairs.py CAPTURE.pcap [--port-min 7400 --port-max 7700]

The capture is taken with tcpdump on `lo` inside the private network namespace, while an
nftables rule on the input hook drops a share of the DDS datagrams (tests/e2e/src/lib.rs,
`launch_lossy`). tcpdump sees a looped-back datagram on its way out, before the input hook, so
a dropped DATA is in the capture once and its repair (the same writer GUID and sequence number
sent again, to the one reader that missed it) is there later. For every user DATA sent more
than once this prints the delay from the first send to the repair, and what came in between on
that writer's link: the HEARTBEAT that revealed the gap (piggybacked on DATA, a standalone
periodic or "tail" HEARTBEAT), the reader's ACKNACK, and the repair. Also the totals of every
submessage kind per second. Pure Python, no dependencies (pcap with Ethernet or Linux cooked
framing, IPv4, UDP).
"""

import argparse
import statistics
import struct
import sys
from collections import Counter, defaultdict

DATA, DATA_FRAG, HEARTBEAT, ACKNACK, GAP, INFO_TS, INFO_DST, NACK_FRAG = (
    0x15, 0x16, 0x07, 0x06, 0x08, 0x09, 0x0E, 0x12)
NAMES = {DATA: "DATA", DATA_FRAG: "DATA_FRAG", HEARTBEAT: "HEARTBEAT", ACKNACK: "ACKNACK",
         GAP: "GAP", INFO_TS: "INFO_TS", INFO_DST: "INFO_DST", NACK_FRAG: "NACK_FRAG"}


def packets(path):
    with open(path, "rb") as f:
        head = f.read(24)
        magic = struct.unpack("<I", head[:4])[0]
        if magic in (0xA1B2C3D4, 0xA1B23C4D):
            en = "<"
        else:
            en = ">"
            magic = struct.unpack(">I", head[:4])[0]
        nano = magic == 0xA1B23C4D
        linktype = struct.unpack(en + "I", head[20:24])[0]
        while True:
            h = f.read(16)
            if len(h) < 16:
                return
            sec, frac, incl, _ = struct.unpack(en + "IIII", h)
            data = f.read(incl)
            t = sec + frac * (1e-9 if nano else 1e-6)
            if linktype == 1:  # Ethernet
                off = 14
            elif linktype == 113:  # Linux cooked
                off = 16
            elif linktype == 276:  # Linux cooked v2
                off = 20
            else:
                sys.exit(f"unsupported link type {linktype}")
            if len(data) < off + 28 or data[off] >> 4 != 4 or data[off + 9] != 17:
                continue
            ihl = (data[off] & 15) * 4
            sport, dport = struct.unpack(">HH", data[off + ihl:off + ihl + 4])
            yield t, sport, dport, data[off + ihl + 8:]


def submessages(rtps):
    """(kind, flags, body) of every submessage of an RTPS message."""
    if rtps[:4] != b"RTPS" or len(rtps) < 20:
        return
    pos = 20
    while pos + 4 <= len(rtps):
        kind, flags = rtps[pos], rtps[pos + 1]
        en = "<" if flags & 1 else ">"
        length = struct.unpack(en + "H", rtps[pos + 2:pos + 4])[0]
        # length 0: the last submessage, to the end of the message, except INFO_TS and PAD,
        # which may be empty (RTPS 9.4.5.1.3; an invalidating INFO_TS separates the messages
        # of a joined datagram, vendor/README.md, patch 10)
        last = length == 0 and kind not in (INFO_TS, 0x01)
        body = rtps[pos + 4:] if last else rtps[pos + 4:pos + 4 + length]
        yield kind, flags, en, body
        if last:
            return
        pos += 4 + length


def sn(en, b):
    hi, lo = struct.unpack(en + "iI", b)
    return (hi << 32) | lo


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("pcap")
    ap.add_argument("--port-min", type=int, default=7400)
    ap.add_argument("--port-max", type=int, default=7700)
    a = ap.parse_args()

    kinds = Counter()
    datagrams = 0
    first_t = last_t = None
    # (writer guid, sn, destination port) -> [t]: a writer sends one copy of a DATA to each
    # reader participant's unicast port; a later copy to the same port is a repair
    sent = defaultdict(list)
    # per writer guid: [(t, what)] of HEARTBEATs and ACKNACKs seen for it
    control = defaultdict(list)
    for t, sport, dport, rtps in packets(a.pcap):
        if not (a.port_min <= dport <= a.port_max):
            continue
        if rtps[:4] != b"RTPS":
            continue
        datagrams += 1
        first_t = t if first_t is None else first_t
        last_t = t
        src = rtps[8:20]
        dst = None
        subs = list(submessages(rtps))
        # writers with DATA in this datagram: their HEARTBEAT in it is piggybacked (a datagram
        # may hold the messages of several writers: vendor/README.md, patch 10)
        data_writers = {body[4:8] for k, _, _, body in subs
                        if k in (DATA, DATA_FRAG) and len(body) >= 8}
        for kind, flags, en, body in subs:
            kinds[NAMES.get(kind, hex(kind))] += 1
            if kind == INFO_DST:
                dst = body[:12]
            elif kind == DATA and len(body) >= 20:
                writer = src + body[8:12]
                if writer[12:][3] & 0xC0:  # built-in entity
                    continue
                sent[(writer, sn(en, body[12:20]), dport)].append(t)
            elif kind == HEARTBEAT and len(body) >= 28:
                writer = src + body[4:8]
                if writer[12:][3] & 0xC0:
                    continue
                final = bool(flags & 2)
                what = ("piggybacked" if body[4:8] in data_writers else "standalone") + (
                    " final" if final else " non-final") + " HEARTBEAT"
                control[writer].append((t, what, sn(en, body[16:24])))
            elif kind == ACKNACK and len(body) >= 20:
                writer = dst + body[4:8] if dst else None
                if writer is None or writer[12:][3] & 0xC0:
                    continue
                base = sn(en, body[8:16])
                nbits = struct.unpack(en + "I", body[16:20])[0]
                words = struct.unpack(en + "%dI" % ((nbits + 31) // 32),
                                      body[20:20 + 4 * ((nbits + 31) // 32)])
                missing = {base + i for i in range(nbits) if words[i // 32] >> (31 - i % 32) & 1}
                control[writer].append((t, "NACK" if missing else "ACK", missing))

    span = (last_t - first_t) if datagrams > 1 else 0
    print(f"{datagrams} DDS datagrams in {span:.2f} s ({datagrams / max(span, 1e-9):.0f}/s)")
    for k, n in kinds.most_common():
        print(f"  {k:10s} {n:8d}  {n / max(span, 1e-9):9.0f}/s")

    delays = []
    phases = defaultdict(list)  # phase -> [ms]
    revealed_by = Counter()
    for (writer, seq, _port), sends in sent.items():
        if len(sends) < 2:
            continue
        t0, t_rep = sends[0], sends[1]
        delays.append((t_rep - t0) * 1e3)
        # the first NACK of that sequence number before the repair, and the first
        # HEARTBEAT of that writer announcing it before the NACK
        nack = next((c for c in control[writer] if t0 < c[0] <= t_rep and c[1] == "NACK"
                     and seq in c[2]), None)
        if nack is None:
            revealed_by["no NACK seen before the repair"] += 1
            continue
        hb = next((c for c in control[writer] if t0 < c[0] <= nack[0] and "HEARTBEAT" in c[1]
                   and c[2] >= seq), None)
        if hb is None:
            revealed_by["no HEARTBEAT before the NACK"] += 1
            continue
        revealed_by[hb[1]] += 1
        phases["lost DATA -> HEARTBEAT announcing it"].append((hb[0] - t0) * 1e3)
        phases["HEARTBEAT -> NACK"].append((nack[0] - hb[0]) * 1e3)
        phases["NACK -> repair"].append((t_rep - nack[0]) * 1e3)
    if not delays:
        print("no repaired user DATA")
        return
    delays.sort()
    q = lambda v, p: sorted(v)[min(len(v) - 1, int(p * len(v)))]
    print(f"{len(delays)} user DATA repaired; lost DATA -> its repair: median "
          f"{statistics.median(delays):.2f} ms, p10 {q(delays, 0.1):.2f}, p90 {q(delays, 0.9):.2f}, "
          f"max {delays[-1]:.2f} ms, sum {sum(delays) / 1e3:.2f} s")
    hist = Counter(bucket(d) for d in delays)
    for b in sorted(hist, key=lambda s: float(s.split()[1])):
        print(f"  {b:>12s}: {hist[b]}")
    print("phases (median / p90 / sum):")
    for k, v in phases.items():
        print(f"  {k:40s} {statistics.median(v):8.2f} / {q(v, 0.9):8.2f} ms / {sum(v) / 1e3:6.2f} s")
    print("the HEARTBEAT that announced the lost sample:")
    for k, n in sorted(revealed_by.items()):
        print(f"  {k}: {n}")


def bucket(ms):
    for edge in (0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000):
        if ms < edge:
            return f"< {edge} ms"
    return ">= 1000 ms"


if __name__ == "__main__":
    main()
