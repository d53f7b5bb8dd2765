#!/usr/bin/env python3
"""Whether the PyPI Cyclone DDS wheel can join a secured domain.

    cyclone_probe.py ENCLAVE_DIR

Creates a plain Cyclone participant (the control: must work), then one with the DDS Security
properties of Cyclone's builtin plugins (dds_security_auth, dds_security_ac, dds_security_crypto)
and the enclave's files. Prints `cyclone_probe: plain participant ok` and either
`cyclone_probe: secured participant created` (the wheel has the plugins: the interop check could
then run secured) or `cyclone_probe: secured participant refused: ...`, and which plugin
libraries the wheel ships. Exit status 0 when the plain participant works (the answer is the
output, not the status); run inside the private network namespace only.
"""
import glob
import os
import sys

import cyclonedds
from cyclonedds.domain import DomainParticipant
from cyclonedds.qos import Policy, Qos

d = "file://" + os.path.abspath(sys.argv[1]) + "/"
plugins = {"auth": ("dds_security_auth", "authentication"),
           "crypto": ("dds_security_crypto", "crypto"),
           "access": ("dds_security_ac", "access_control")}
props = {}
for kind, (lib, fn) in plugins.items():
    props[f"dds.sec.{kind}.library.path"] = lib
    props[f"dds.sec.{kind}.library.init"] = f"init_{fn}"
    props[f"dds.sec.{kind}.library.finalize"] = f"finalize_{fn}"
props.update({
    "dds.sec.auth.identity_ca": d + "identity_ca.cert.pem",
    "dds.sec.auth.identity_certificate": d + "cert.pem",
    "dds.sec.auth.private_key": d + "key.pem",
    "dds.sec.access.permissions_ca": d + "permissions_ca.cert.pem",
    "dds.sec.access.governance": d + "governance.p7s",
    "dds.sec.access.permissions": d + "permissions.p7s",
})
pkg = os.path.dirname(os.path.dirname(cyclonedds.__file__))
libs = sorted(os.path.basename(p) for p in glob.glob(os.path.join(pkg, "cyclonedds*", "**", "*.so*"), recursive=True))
print(f"cyclone_probe: shared libraries in the wheel: {', '.join(libs)}")
print("cyclone_probe: security plugin libraries in the wheel: "
      + (", ".join(l for l in libs if "security" in l) or "none"))
DomainParticipant(0)
print("cyclone_probe: plain participant ok")
try:
    DomainParticipant(0, qos=Qos(*[Policy.Property(k, v) for k, v in props.items()]))
    print("cyclone_probe: secured participant created")
except Exception as e:  # the wheel without plugins: DDS_RETCODE_ERROR
    print(f"cyclone_probe: secured participant refused: {e}")
