"""Malformed RTPS datagrams from a plain UDP socket (tests/fault_inject/run.sh).

Sends, round robin, to every port of 127.0.0.1:7400-7700 (where every DDS participant of
domain 0 has its discovery and user unicast ports) and to the SPDP multicast group
239.255.0.1:7400 (multicast TTL 0, loopback interface), and every other datagram to one of
the ports of that range that are bound in the namespace (read from /proc/net/udp every 0.5 s,
so the participants get most of the junk): a mix of

  random      random bytes, 0-1400 of them
  rtps_rand   the "RTPS" magic followed by random bytes
  submsgs     a valid RTPS header, then 1-6 submessages of every kind RTPS defines (and
              unknown ones) with random flags, lengths that overrun the datagram or are 0, and
              random bodies; reader entity ids are the builtin ones (SPDP, SEDP, participant
              message), so the junk gets past the dispatch to a reader
  trunc_data  a DATA submessage to the SPDP reader cut at a random byte
  spdp_plist  a complete DATA to the SPDP reader whose payload is a malformed parameter list
              (PL_CDR_LE/BE, lengths beyond the end, no sentinel, odd lengths, bad locators)
  hb_acknack  HEARTBEAT with first > last or negative sequence numbers, ACKNACK and GAP with
              bitmaps of more than 256 bits, NACK_FRAG / HEARTBEAT_FRAG with nonsense
  data_frag   DATA_FRAG to the SPDP reader with a bounded sample size (<= 64 KiB) and
              inconsistent fragment numbers / sizes

Bounded by --max datagrams and --seconds, and paced at --rate datagrams/s. Refuses to run
unless every network interface is `lo` (the private network namespace of tests/e2e/run.sh
--netns), so nothing can leave the machine. Writes a JSON summary (datagrams and bytes per
kind, send errors).
"""

import argparse
import json
import os
import random
import socket
import struct
import sys
import time

SPDP_GROUP = "239.255.0.1"
PORTS = range(7400, 7701)

# RTPS submessage ids (RTPS 2.5, 9.4.5.1.1) and a few that are not
PAD, ACKNACK, HEARTBEAT, GAP, INFO_TS, INFO_SRC, INFO_REPLY_IP4 = 0x01, 0x06, 0x07, 0x08, 0x09, 0x0C, 0x0D
INFO_DST, INFO_REPLY, NACK_FRAG, HEARTBEAT_FRAG, DATA, DATA_FRAG = 0x0E, 0x0F, 0x12, 0x13, 0x15, 0x16
SEC_BODY, SEC_PREFIX, SEC_POSTFIX, SRTPS_PREFIX, SRTPS_POSTFIX = 0x30, 0x31, 0x32, 0x33, 0x34
KINDS = [PAD, ACKNACK, HEARTBEAT, GAP, INFO_TS, INFO_SRC, INFO_REPLY_IP4, INFO_DST, INFO_REPLY,
         NACK_FRAG, HEARTBEAT_FRAG, DATA, DATA_FRAG, SEC_BODY, SEC_PREFIX, SEC_POSTFIX,
         SRTPS_PREFIX, SRTPS_POSTFIX, 0x00, 0x02, 0x05, 0x14, 0x7F, 0x80, 0xFF]

# builtin entity ids (RTPS 9.3.1.3 / 9.6.2.2)
SPDP_WRITER, SPDP_READER = 0x000100C2, 0x000100C7
SEDP_PUB_WRITER, SEDP_PUB_READER = 0x000003C2, 0x000003C7
SEDP_SUB_WRITER, SEDP_SUB_READER = 0x000004C2, 0x000004C7
PMSG_WRITER, PMSG_READER = 0x000200C2, 0x000200C7
READERS = [SPDP_READER, SEDP_PUB_READER, SEDP_SUB_READER, PMSG_READER, 0]
WRITERS = [SPDP_WRITER, SEDP_PUB_WRITER, SEDP_SUB_WRITER, PMSG_WRITER]


def eid(x):
    return struct.pack(">I", x)  # entity ids are byte arrays, big-endian as written


def rtps_header(rng):
    version = rng.choice([b"\x02\x01", b"\x02\x03", b"\x02\x04", b"\x02\x05", b"\x03\x00", b"\x01\x00"])
    vendor = rng.choice([b"\x01\x10", b"\x01\x12", b"\x01\x0f", b"\xff\xff"])
    return b"RTPS" + version + vendor + rng.randbytes(12)


def submsg(kind, flags, body, length=None):
    le = flags & 1
    n = len(body) if length is None else length
    return struct.pack("<BBH" if le else ">BBH", kind, flags, n & 0xFFFF) + body


def sn(rng, le, weird=True):
    if weird and rng.random() < 0.5:
        high = rng.choice([-1, -(2**31), 2**31 - 1, 0])
        low = rng.choice([0, 0xFFFFFFFF, rng.getrandbits(32)])
    else:
        high, low = 0, rng.randrange(0, 1000)
    return struct.pack("<iI" if le else ">iI", high, low)


def snset(rng, le):
    num_bits = rng.choice([0, 1, 31, 32, 256, 257, 1000, 0xFFFFFFFF])
    words = rng.randrange(0, 10)
    return sn(rng, le) + struct.pack("<I" if le else ">I", num_bits) + rng.randbytes(4 * words)


def plist(rng, le):
    out = bytearray(b"\x00\x03\x00\x00" if le else b"\x00\x02\x00\x00")  # PL_CDR_LE / PL_CDR_BE
    pk = "<HH" if le else ">HH"
    for _ in range(rng.randrange(0, 12)):
        pid = rng.choice([0x0015, 0x0016, 0x0050, 0x0031, 0x0032, 0x0048, 0x0002, 0x0058, 0x0077,
                          0x0062, 0x0005, 0x0007, 0x8000, 0x3FFF, rng.getrandbits(16)])
        body = rng.randbytes(rng.randrange(0, 64))
        length = rng.choice([len(body), len(body) + 4, 0xFFFF, len(body) | 1, 0])
        out += struct.pack(pk, pid, length) + body
    if rng.random() < 0.5:
        out += struct.pack(pk, 0x0001, 0)  # PID_SENTINEL
    return bytes(out)


def data_body(rng, le, reader, writer, payload):
    extra = b"\x00\x00"
    to_qos = struct.pack("<H" if le else ">H", rng.choice([16, 16, 0, 4, 0xFFFF]))
    return extra + to_qos + eid(reader) + eid(writer) + sn(rng, le, weird=False) + payload


def random_submessage(rng):
    kind = rng.choice(KINDS)
    flags = rng.getrandbits(8)
    le = flags & 1
    if kind == DATA:
        body = data_body(rng, le, rng.choice(READERS), rng.choice(WRITERS),
                         rng.choice([plist(rng, le), rng.randbytes(rng.randrange(0, 200))]))
    elif kind == DATA_FRAG:
        payload = rng.randbytes(rng.randrange(0, 300))
        body = (b"\x00\x00" + struct.pack("<H" if le else ">H", 28) + eid(rng.choice(READERS))
                + eid(rng.choice(WRITERS)) + sn(rng, le, weird=False)
                + struct.pack("<IHHI" if le else ">IHHI", rng.choice([0, 1, 2, 0xFFFFFFFF]),
                              rng.choice([0, 1, 0xFFFF]), rng.choice([0, 1, 8, 1024, 0xFFFF]),
                              rng.choice([0, 1, len(payload), 65536]))
                + payload)
    elif kind in (HEARTBEAT, HEARTBEAT_FRAG):
        body = eid(rng.choice(READERS)) + eid(rng.choice(WRITERS)) + sn(rng, le) + sn(rng, le) + rng.randbytes(4)
    elif kind in (ACKNACK, NACK_FRAG, GAP):
        body = eid(rng.choice(WRITERS)) + eid(rng.choice(READERS)) + sn(rng, le) + snset(rng, le) + rng.randbytes(4)
    elif kind == INFO_TS:
        body = rng.randbytes(rng.choice([0, 4, 8, 12]))
    elif kind == INFO_DST:
        body = rng.randbytes(rng.choice([0, 11, 12, 16]))
    elif kind in (INFO_SRC, INFO_REPLY, INFO_REPLY_IP4):
        body = rng.randbytes(rng.choice([0, 8, 20, 24, 40]))
    else:
        body = rng.randbytes(rng.randrange(0, 64))
    # the length field: right, 0 ("to the end"), beyond the datagram, or short
    length = rng.choice([None, None, 0, len(body) + rng.randrange(1, 2000), max(len(body) - 3, 0), 0xFFFF])
    if rng.random() < 0.3:
        body = body[: rng.randrange(0, len(body) + 1)]  # truncated
    return submsg(kind, flags, body, length)


def make(kind, rng):
    if kind == "random":
        return rng.randbytes(rng.randrange(0, 1400))
    if kind == "rtps_rand":
        return b"RTPS" + rng.randbytes(rng.randrange(0, 400))
    if kind == "submsgs":
        return rtps_header(rng) + b"".join(random_submessage(rng) for _ in range(rng.randrange(1, 7)))
    if kind == "trunc_data":
        le = 1
        full = submsg(DATA, 0x05, data_body(rng, le, SPDP_READER, SPDP_WRITER, plist(rng, le)))
        msg = rtps_header(rng) + full
        return msg[: rng.randrange(20, len(msg) + 1)]
    if kind == "spdp_plist":
        le = rng.getrandbits(1)
        return rtps_header(rng) + submsg(DATA, 0x04 | le, data_body(rng, le, SPDP_READER, SPDP_WRITER, plist(rng, le)))
    if kind == "hb_acknack":
        le = 1
        k = rng.choice([HEARTBEAT, ACKNACK, GAP, NACK_FRAG, HEARTBEAT_FRAG])
        if k in (HEARTBEAT, HEARTBEAT_FRAG):
            body = eid(rng.choice(READERS)) + eid(rng.choice(WRITERS)) + sn(rng, le) + sn(rng, le) + struct.pack("<I", rng.getrandbits(32))
        else:
            body = eid(rng.choice(WRITERS)) + eid(rng.choice(READERS)) + sn(rng, le) + snset(rng, le) + struct.pack("<I", rng.getrandbits(32))
        info_dst = submsg(INFO_DST, 0x01, rng.randbytes(12))
        return rtps_header(rng) + (info_dst if rng.random() < 0.3 else b"") + submsg(k, 0x01 | (rng.getrandbits(1) << 1), body)
    if kind == "data_frag":
        le = 1
        data_size = rng.choice([0, 1, 100, 1024, 65536])
        frag_size = rng.choice([0, 1, 7, 512, 1024, 0xFFFF])
        payload = rng.randbytes(rng.randrange(0, 600))
        body = (b"\x00\x00" + struct.pack("<H", 28) + eid(SPDP_READER) + eid(SPDP_WRITER)
                + sn(rng, le, weird=False)
                + struct.pack("<IHHI", rng.choice([0, 1, 2, 1000, 0xFFFFFFFF]), rng.choice([0, 1, 2, 0xFFFF]),
                              frag_size, data_size)
                + payload)
        return rtps_header(rng) + submsg(DATA_FRAG, 0x01, body)
    raise ValueError(kind)


MIX = ["random"] * 2 + ["rtps_rand"] * 2 + ["submsgs"] * 4 + ["trunc_data", "spdp_plist", "spdp_plist",
                                                            "hb_acknack", "hb_acknack", "data_frag"]


def bound_ports():
    """UDP ports in 7400-7700 bound in this network namespace (/proc/net/udp is per
    namespace): the DDS participants' sockets, Cyclone's included."""
    ports = set()
    for path in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            with open(path) as f:
                next(f)
                for line in f:
                    port = int(line.split()[1].rsplit(":", 1)[1], 16)
                    if PORTS.start <= port < PORTS.stop:
                        ports.add(port)
        except OSError:
            pass
    return sorted(ports)


def only_loopback():
    # the interfaces of this process's network namespace (netlink; /sys/class/net would show
    # the namespace sysfs was mounted in)
    names = sorted(name for _, name in socket.if_nameindex())
    return names == ["lo"], names


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--summary", required=True)
    ap.add_argument("--max", type=int, default=100_000, help="datagrams at most")
    ap.add_argument("--seconds", type=float, default=20.0, help="send for at most this long")
    ap.add_argument("--rate", type=float, default=8000.0, help="datagrams per second")
    ap.add_argument("--stop", help="stop as soon as this file exists")
    ap.add_argument("--seed", type=int, default=20261215)
    ap.add_argument("--ports", help="P,P,...: aim every other datagram at these ports instead of "
                    "the bound ones (tests/fault_inject/startup_flood.sh: the ports of a "
                    "participant that does not exist yet)")
    args = ap.parse_args()
    fixed_ports = None
    if args.ports:
        try:
            fixed_ports = sorted({int(p) for p in args.ports.split(",")})
        except ValueError:
            sys.exit(f"junk: --ports: not a comma-separated list of ports: {args.ports!r}")
        if not fixed_ports or any(not 0 < p < 65536 for p in fixed_ports):
            sys.exit(f"junk: --ports: a port is outside 1-65535: {args.ports!r}")
    ok, names = only_loopback()
    if not ok or os.environ.get("FORMATION_E2E_IN_NETNS") != "1":
        sys.exit(f"junk: refusing to send: not in the private network namespace (interfaces {names})")
    rng = random.Random(args.seed)
    uni = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mc.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)  # never beyond this host
    mc.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
    mc.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
    # every other datagram to a port a participant has bound (refreshed every 0.5 s), the rest
    # round robin over the whole range and the SPDP group
    sweep = [(uni, ("127.0.0.1", p)) for p in PORTS] + [(mc, (SPDP_GROUP, 7400))] * 10
    bound, refreshed, to_bound, bound_seen = [], -1.0, 0, set()
    sent, nbytes, errors = {}, 0, {}
    t0 = time.monotonic()
    n = 0
    batch = 50
    while n < args.max:
        now = time.monotonic() - t0
        if now > args.seconds or (args.stop and os.path.exists(args.stop)):
            break
        # pace: at most rate * elapsed datagrams so far
        if now - refreshed > 0.5:
            bound, refreshed = (fixed_ports or bound_ports()), now
            bound_seen.update(bound)
        ahead = n - args.rate * now
        if ahead > 0:
            time.sleep(min(ahead / args.rate, 0.05))
            continue
        for _ in range(min(batch, args.max - n)):
            kind = rng.choice(MIX)
            data = make(kind, rng)[:65000]
            if bound and n % 2:
                sock, addr = uni, ("127.0.0.1", bound[(n // 2) % len(bound)])
            else:
                sock, addr = sweep[(n // 2) % len(sweep)]
            try:
                sock.sendto(data, addr)
                sent[kind] = sent.get(kind, 0) + 1
                nbytes += len(data)
                to_bound += addr[1] in bound_seen or addr[0] == SPDP_GROUP
            except OSError as e:
                errors[e.strerror] = errors.get(e.strerror, 0) + 1
            n += 1
    elapsed = time.monotonic() - t0
    total = sum(sent.values())
    with open(args.summary, "w") as f:
        json.dump({"datagrams": total, "bytes": nbytes, "per_kind": sent, "send_errors": errors,
                   "to_participant_ports": to_bound, "participant_ports": sorted(bound_seen),
                   "seconds": elapsed, "targets": f"127.0.0.1:{PORTS.start}-{PORTS.stop - 1}, {SPDP_GROUP}:7400"},
                  f, indent=1)
    print(f"junk: {total} datagrams ({nbytes} bytes) in {elapsed:.1f} s, {to_bound} to the "
          f"{len(bound_seen)} bound ports or the SPDP group, errors {errors}", file=sys.stderr)


if __name__ == "__main__":
    main()
