#!/usr/bin/env python3
"""Check formation_msgs' CDR bytes and message definitions against rosbags (ROS 2 Jazzy).

Run by tests/cdr_interop/run.sh; see there for the order of the phases.

``compare --dir DIR``
    Reads DIR/manifest.json and DIR/rust/<key>.bin written by the Rust test
    ``msgs/tests/cdr_interop.rs`` (export phase). For every sample it builds the same value with
    rosbags' Jazzy type store (SteeringCommand registered from its .msg file) and checks that

    * rosbags' ``serialize_cdr`` gives the same bytes as RustDDS. Both include the 4-byte
      encapsulation header (00 01 00 00, CDR little endian), so the comparison is of the whole
      serialized payload;
    * rosbags' ``deserialize_cdr`` of the Rust bytes gives back the sample value;

    and for every type that the ros2msg definition text exported by Rust parses to exactly the
    Jazzy field definitions (names, types, order, constants) of the type and of each of its
    dependencies, with the same RIHS01 type hash. It writes the rosbags bytes to
    DIR/rosbags/<key>.bin for the Rust verify phase and its results to DIR/results_python.json.

``summary --dir DIR``
    Merges DIR/results_python.json and DIR/results_rust.json, prints every failure and the line
    ``cdr_interop: N passed, M failed``; exits 1 unless everything passed.

The samples below must stay identical to ``samples()`` in msgs/tests/cdr_interop.rs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any, Callable

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

ROOT = Path(__file__).resolve().parents[2]
STEERING_MSG = ROOT / 'msgs/ros/formation_msgs/msg/SteeringCommand.msg'
STEERING = 'formation_msgs/msg/SteeringCommand'
LE_HEADER = bytes([0x00, 0x01, 0x00, 0x00])


def jazzy_store() -> Typestore:
    """Jazzy type store plus SteeringCommand from the ROS package's .msg file."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(STEERING_MSG.read_text(), STEERING))
    return store


# ---- Sample values (mirrored in msgs/tests/cdr_interop.rs) ----------------------------------


class Builder:
    """Shorthands for building rosbags message objects."""

    def __init__(self, store: Typestore) -> None:
        self.t = store.types

    def time(self, sec: int, nanosec: int) -> Any:
        return self.t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)

    def duration(self, sec: int, nanosec: int) -> Any:
        return self.t['builtin_interfaces/msg/Duration'](sec=sec, nanosec=nanosec)

    def header(self, sec: int, nanosec: int, frame_id: str) -> Any:
        return self.t['std_msgs/msg/Header'](stamp=self.time(sec, nanosec), frame_id=frame_id)

    def vector3(self, x: float, y: float, z: float) -> Any:
        return self.t['geometry_msgs/msg/Vector3'](x=x, y=y, z=z)

    def point(self, x: float, y: float, z: float) -> Any:
        return self.t['geometry_msgs/msg/Point'](x=x, y=y, z=z)

    def quaternion(self, x: float, y: float, z: float, w: float) -> Any:
        return self.t['geometry_msgs/msg/Quaternion'](x=x, y=y, z=z, w=w)

    def color(self, r: float, g: float, b: float, a: float) -> Any:
        return self.t['std_msgs/msg/ColorRGBA'](r=r, g=g, b=b, a=a)

    def pose(self) -> Any:
        return self.t['geometry_msgs/msg/Pose'](
            position=self.point(10.0, -0.5, math.pi),
            orientation=self.quaternion(0.0, 0.0, 0.3826834323650898, 0.9238795325112867),
        )

    def default_pose(self) -> Any:
        return self.t['geometry_msgs/msg/Pose'](
            position=self.point(0.0, 0.0, 0.0), orientation=self.quaternion(0.0, 0.0, 0.0, 1.0)
        )

    def twist(self) -> Any:
        return self.t['geometry_msgs/msg/Twist'](
            linear=self.vector3(0.5, -1.25, 0.0), angular=self.vector3(0.0, 0.0, 0.3)
        )

    def transform(self) -> Any:
        return self.t['geometry_msgs/msg/Transform'](
            translation=self.vector3(1.25, -3.5, 0.0),
            rotation=self.quaternion(0.0, 0.0, 0.3826834323650898, 0.9238795325112867),
        )

    def transform_stamped(self) -> Any:
        return self.t['geometry_msgs/msg/TransformStamped'](
            header=self.header(12, 500_000_000, 'world'),
            child_frame_id='team_a/agent_1',
            transform=self.transform(),
        )

    def accel(self, linear: Any, angular: Any) -> Any:
        return self.t['geometry_msgs/msg/Accel'](linear=linear, angular=angular)

    def pose_with_covariance(self) -> Any:
        covariance = np.array([i * 0.5 - 3.0 for i in range(36)], dtype=np.float64)
        return self.t['geometry_msgs/msg/PoseWithCovariance'](
            pose=self.pose(), covariance=covariance
        )

    def twist_with_covariance(self) -> Any:
        covariance = np.array([0.01 * i for i in range(36)], dtype=np.float64)
        return self.t['geometry_msgs/msg/TwistWithCovariance'](
            twist=self.twist(), covariance=covariance
        )

    def image(self, header: Any, fmt: str, data: list[int]) -> Any:
        return self.t['sensor_msgs/msg/CompressedImage'](
            header=header, format=fmt, data=np.array(data, dtype=np.uint8)
        )

    def uv(self, u: float, v: float) -> Any:
        return self.t['visualization_msgs/msg/UVCoordinate'](u=u, v=v)

    def mesh_file(self, filename: str, data: list[int]) -> Any:
        return self.t['visualization_msgs/msg/MeshFile'](
            filename=filename, data=np.array(data, dtype=np.uint8)
        )

    def marker(self, **fields: Any) -> Any:
        """A Marker with the Rust Default values, overridden by ``fields``."""
        values: dict[str, Any] = {
            'header': self.header(0, 0, ''),
            'ns': '',
            'id': 0,
            'type': 0,
            'action': 0,
            'pose': self.default_pose(),
            'scale': self.vector3(0.0, 0.0, 0.0),
            'color': self.color(0.0, 0.0, 0.0, 0.0),
            'lifetime': self.duration(0, 0),
            'frame_locked': False,
            'points': [],
            'colors': [],
            'texture_resource': '',
            'texture': self.image(self.header(0, 0, ''), '', []),
            'uv_coordinates': [],
            'text': '',
            'mesh_resource': '',
            'mesh_file': self.mesh_file('', []),
            'mesh_use_embedded_materials': False,
        }
        values.update(fields)
        return self.t['visualization_msgs/msg/Marker'](**values)

    def marker_full(self) -> Any:
        return self.marker(
            header=self.header(7, 8, 'world'),
            ns='agents',
            id=3,
            type=7,  # SPHERE_LIST
            action=0,  # ADD
            pose=self.pose(),
            scale=self.vector3(0.2, 0.2, 0.2),
            color=self.color(1.0, 0.5, 0.0, 0.75),
            lifetime=self.duration(1, 500_000_000),
            frame_locked=True,
            points=[self.point(1.0, 2.0, 3.0), self.point(-1.0, 0.5, 0.0), self.point(0.0, 0.0, -7.5)],
            colors=[
                self.color(1.0, 0.0, 0.0, 1.0),
                self.color(0.0, 1.0, 0.0, 0.5),
                self.color(0.0, 0.0, 1.0, 0.25),
            ],
            texture_resource='embedded://tex',
            texture=self.image(self.header(1, 2, 'cam'), 'png', [1, 2, 3, 4, 5]),
            uv_coordinates=[self.uv(0.0, 0.5), self.uv(1.0, 0.25)],
            text='agent \u00fc 3',
            mesh_resource='',
            mesh_file=self.mesh_file('a.stl', [9, 8, 7]),
            mesh_use_embedded_materials=True,
        )

    def marker_text(self) -> Any:
        return self.marker(
            header=self.header(7, 8, 'world'),
            ns='labels',
            id=-1,
            type=9,  # TEXT_VIEW_FACING
            action=0,  # MODIFY (== ADD)
            scale=self.vector3(0.0, 0.0, 0.3),
            color=self.color(1.0, 1.0, 1.0, 1.0),
            text='p^s',
        )

    def steering(self, header: Any, f: Any, tau: Any, q: Any, omega: Any) -> Any:
        return self.t[STEERING](
            header=header,
            linear_acceleration=f,
            angular_acceleration=tau,
            orientation=q,
            angular_velocity=omega,
        )


def samples(b: Builder) -> dict[str, Callable[[], Any]]:
    """Sample key -> builder of the rosbags message (key: type name with / -> __, variant)."""
    t = b.t

    def diagnostic_status() -> Any:
        return t['diagnostic_msgs/msg/DiagnosticStatus'](
            level=1,  # WARN
            name='/agent_3',
            message='edge 3<-1 silent',
            hardware_id='host/42',
            values=[
                t['diagnostic_msgs/msg/KeyValue'](key='sensor_timeout', value='2'),
                t['diagnostic_msgs/msg/KeyValue'](key='age_steering_s', value='0.010'),
            ],
        )

    return {
        'builtin_interfaces__msg__Time__basic': lambda: b.time(1_700_000_123, 456_789_012),
        'builtin_interfaces__msg__Time__negative': lambda: b.time(-2, 300_000_000),
        'builtin_interfaces__msg__Duration__basic': lambda: b.duration(5, 250_000_000),
        'std_msgs__msg__Header__world': lambda: b.header(12, 345_678_901, 'world'),
        'std_msgs__msg__Header__empty_frame': lambda: b.header(0, 0, ''),
        'std_msgs__msg__Header__long_frame': lambda: b.header(-1, 999_999_999, 'agent_1/base_link'),
        'std_msgs__msg__ColorRGBA__basic': lambda: b.color(0.125, 0.5, 0.75, 1.0),
        'geometry_msgs__msg__Vector3__basic': lambda: b.vector3(1.5, -2.25, 0.001),
        'geometry_msgs__msg__Point__basic': lambda: b.point(10.0, -0.5, math.pi),
        'geometry_msgs__msg__Quaternion__basic': lambda: b.quaternion(
            0.0, 0.0, 0.3826834323650898, 0.9238795325112867
        ),
        'geometry_msgs__msg__Quaternion__default': lambda: b.quaternion(0.0, 0.0, 0.0, 1.0),
        'geometry_msgs__msg__Pose__basic': b.pose,
        'geometry_msgs__msg__PoseWithCovariance__basic': b.pose_with_covariance,
        'geometry_msgs__msg__Twist__basic': b.twist,
        'geometry_msgs__msg__TwistWithCovariance__basic': b.twist_with_covariance,
        'geometry_msgs__msg__Accel__basic': lambda: b.accel(
            b.vector3(0.1, 0.2, -9.81), b.vector3(0.0, 0.0, -0.05)
        ),
        'geometry_msgs__msg__AccelStamped__basic': lambda: t['geometry_msgs/msg/AccelStamped'](
            header=b.header(3, 141_592_653, 'world'),
            accel=b.accel(b.vector3(-0.75, 0.25, 0.0), b.vector3(0.0, 0.0, 0.0)),
        ),
        'geometry_msgs__msg__Vector3Stamped__basic': lambda: t['geometry_msgs/msg/Vector3Stamped'](
            header=b.header(2, 500_000_000, 'world'), vector=b.vector3(-1.0, 2.0, 0.0)
        ),
        'geometry_msgs__msg__PoseStamped__basic': lambda: t['geometry_msgs/msg/PoseStamped'](
            header=b.header(1_765_800_000, 123_456_789, 'world'), pose=b.pose()
        ),
        'geometry_msgs__msg__TwistStamped__basic': lambda: t['geometry_msgs/msg/TwistStamped'](
            header=b.header(7, 8, 'team_a/agent_2'), twist=b.twist()
        ),
        'geometry_msgs__msg__Transform__basic': b.transform,
        'geometry_msgs__msg__TransformStamped__basic': b.transform_stamped,
        'tf2_msgs__msg__TFMessage__two': lambda: t['tf2_msgs/msg/TFMessage'](
            transforms=[
                b.transform_stamped(),
                t['geometry_msgs/msg/TransformStamped'](
                    header=b.header(4, 0, 'world'),
                    child_frame_id='formation',
                    transform=t['geometry_msgs/msg/Transform'](
                        translation=b.vector3(0.0, 0.0, 0.0),
                        rotation=b.quaternion(0.0, 0.0, 0.0, 1.0),
                    ),
                ),
            ]
        ),
        'tf2_msgs__msg__TFMessage__empty': lambda: t['tf2_msgs/msg/TFMessage'](transforms=[]),
        'nav_msgs__msg__Odometry__basic': lambda: t['nav_msgs/msg/Odometry'](
            header=b.header(100, 5, 'world'),
            child_frame_id='agent_3',
            pose=b.pose_with_covariance(),
            twist=b.twist_with_covariance(),
        ),
        'rosgraph_msgs__msg__Clock__basic': lambda: t['rosgraph_msgs/msg/Clock'](
            clock=b.time(42, 1)
        ),
        'sensor_msgs__msg__CompressedImage__basic': lambda: b.image(
            b.header(5, 6, 'camera'), 'png', [0x89, ord('P'), ord('N'), ord('G'), 0, 255, 7]
        ),
        'visualization_msgs__msg__UVCoordinate__basic': lambda: b.uv(0.25, 0.75),
        'visualization_msgs__msg__MeshFile__basic': lambda: b.mesh_file('m.stl', [1, 2, 3]),
        'visualization_msgs__msg__Marker__full': b.marker_full,
        'visualization_msgs__msg__Marker__text': b.marker_text,
        'visualization_msgs__msg__Marker__default': b.marker,
        'visualization_msgs__msg__MarkerArray__two': lambda: t['visualization_msgs/msg/MarkerArray'](
            markers=[b.marker_full(), b.marker_text()]
        ),
        'visualization_msgs__msg__MarkerArray__empty': lambda: t[
            'visualization_msgs/msg/MarkerArray'
        ](markers=[]),
        'rcl_interfaces__msg__Log__basic': lambda: t['rcl_interfaces/msg/Log'](
            stamp=b.time(3, 4),
            level=30,  # WARN
            name='agent_node',
            msg='stale input from agent_2',
            file='agent_node/src/main.rs',
            function='on_measurement',
            line=123,
        ),
        'formation_msgs__msg__SteeringCommand__basic': lambda: b.steering(
            b.header(9, 10, 'world'),
            b.vector3(0.1, -0.2, 0.0),
            b.vector3(0.0, 0.0, 0.05),
            b.quaternion(0.0, 0.0, 0.14943813247359922, 0.9887710779360422),
            b.vector3(0.0, 0.0, 0.3),
        ),
        'diagnostic_msgs__msg__KeyValue__basic': lambda: t['diagnostic_msgs/msg/KeyValue'](
            key='dropped_measurement_invalid', value='3'
        ),
        'diagnostic_msgs__msg__DiagnosticStatus__basic': lambda: diagnostic_status(),
        'diagnostic_msgs__msg__DiagnosticArray__two': lambda: t['diagnostic_msgs/msg/DiagnosticArray'](
            header=b.header(11, 12, ''),
            status=[diagnostic_status(), t['diagnostic_msgs/msg/DiagnosticStatus'](
                level=0, name='', message='', hardware_id='', values=[]
            )],
        ),
        'diagnostic_msgs__msg__DiagnosticArray__empty': lambda: t[
            'diagnostic_msgs/msg/DiagnosticArray'
        ](header=b.header(0, 0, ''), status=[]),
        'formation_msgs__msg__SteeringCommand__default': lambda: b.steering(
            b.header(0, 0, ''),
            b.vector3(0.0, 0.0, 0.0),
            b.vector3(0.0, 0.0, 0.0),
            b.quaternion(0.0, 0.0, 0.0, 1.0),
            b.vector3(0.0, 0.0, 0.0),
        ),
    }


# ---- Comparisons --------------------------------------------------------------------------


def difference(a: Any, b: Any, path: str = 'msg') -> str | None:
    """First difference between two rosbags values (exact, types included), or None."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        if type(a).__name__ != type(b).__name__:
            return f'{path}: type {type(a).__name__} != {type(b).__name__}'
        for field in dataclasses.fields(a):
            if diff := difference(getattr(a, field.name), getattr(b, field.name), f'{path}.{field.name}'):
                return diff
        return None
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.dtype != b.dtype or a.shape != b.shape or not np.array_equal(a, b):
            return f'{path}: {a!r} != {b!r}'
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f'{path}: length {len(a)} != {len(b)}'
        for i, (x, y) in enumerate(zip(a, b)):
            if diff := difference(x, y, f'{path}[{i}]'):
                return diff
        return None
    if type(a) is not type(b) and not (isinstance(a, (int, float)) and isinstance(b, (int, float))):
        return f'{path}: {a!r} ({type(a).__name__}) != {b!r} ({type(b).__name__})'
    if a != b:
        return f'{path}: {a!r} != {b!r}'
    return None


def hexdiff(ours: bytes, theirs: bytes) -> str:
    """Describe where two byte strings first differ."""
    at = next((i for i, (x, y) in enumerate(zip(ours, theirs)) if x != y), min(len(ours), len(theirs)))
    lo, hi = max(0, at - 8), at + 8
    return (
        f'lengths rosbags {len(ours)} vs rust {len(theirs)}, first difference at byte {at}: '
        f'rosbags {ours[lo:hi].hex(" ")} | rust {theirs[lo:hi].hex(" ")}'
    )


def normalize(fielddefs: Any) -> Any:
    """(constants, fields) with the .msg spelling 'byte' of constants mapped to 'uint8'.

    rosbags parses ``byte DEBUG=10`` in a .msg as type 'byte' while its Jazzy store (generated
    from the IDL, where byte is octet) says 'uint8'; both are one unsigned octet in CDR.
    """
    constants, fields = fielddefs
    constants = [(name, 'uint8' if typ in {'byte', 'octet'} else typ, value) for name, typ, value in constants]
    return constants, fields


def compare(directory: Path) -> int:
    store = jazzy_store()
    manifest = json.loads((directory / 'manifest.json').read_text())
    builders = samples(Builder(store))
    results: dict[str, str | None] = {}
    (directory / 'rosbags').mkdir(exist_ok=True)

    rust_keys = {entry['key']: entry['type_name'] for entry in manifest['samples']}
    for key in sorted(set(builders) - set(rust_keys)):
        results[f'sample exists on both sides: {key}'] = 'only in check_cdr.py, not in the Rust test'
    for key in sorted(set(rust_keys) - set(builders)):
        results[f'sample exists on both sides: {key}'] = 'only in the Rust test, not in check_cdr.py'

    for key, type_name in sorted(rust_keys.items()):
        if key not in builders:
            continue
        message = builders[key]()
        if message.__msgtype__ != type_name:
            results[f'bytes equal: {key}'] = f'python builds {message.__msgtype__}, rust {type_name}'
            continue
        ours = bytes(store.serialize_cdr(message, type_name, little_endian=True))
        (directory / 'rosbags' / f'{key}.bin').write_bytes(ours)
        theirs = (directory / 'rust' / f'{key}.bin').read_bytes()

        name = f'rosbags and RustDDS bytes equal: {key}'
        if ours[:4] != LE_HEADER:
            results[name] = f'unexpected rosbags encapsulation header {ours[:4].hex(" ")}'
        elif ours != theirs:
            results[name] = hexdiff(ours, theirs)
        else:
            results[name] = None

        name = f'rosbags decodes RustDDS bytes: {key}'
        try:
            decoded = store.deserialize_cdr(theirs, type_name)
            results[name] = difference(decoded, message)
        except Exception as exc:  # noqa: BLE001 - any failure is a finding
            results[name] = f'{type(exc).__name__}: {exc}'

    for entry in manifest['types']:
        type_name = entry['type_name']
        name = f'definition parses to the Jazzy type: {type_name}'
        results[name] = check_definition(store, type_name, (directory / entry['definition_file']).read_text())
        expected_dds = type_name.replace('/msg/', '::msg::dds_::').replace('/', '::') + '_'
        if entry['dds_type_name'] != expected_dds:
            results[name] = f'DDS type name {entry["dds_type_name"]!r}, expected {expected_dds!r}'

    (directory / 'results_python.json').write_text(json.dumps(results, indent=2, sort_keys=True))
    failed = [f'{k}: {v}' for k, v in results.items() if v is not None]
    for line in failed:
        print(f'FAIL {line}', file=sys.stderr)
    print(f'check_cdr compare: {len(results) - len(failed)} passed, {len(failed)} failed')
    return 1 if failed else 0


def check_definition(store: Typestore, type_name: str, definition: str) -> str | None:
    """None if the ros2msg definition describes exactly the reference types."""
    try:
        parsed = get_types_from_msg(definition, type_name)
    except Exception as exc:  # noqa: BLE001
        return f'does not parse: {type(exc).__name__}: {exc}'
    if type_name not in parsed:
        return f'parsed types {sorted(parsed)} lack {type_name}'
    for name, fielddefs in parsed.items():
        if name not in store.fielddefs:
            return f'defines {name}, which Jazzy does not have'
        if normalize(fielddefs) != normalize(store.fielddefs[name]):
            return f'{name}: parsed {fielddefs}\n    jazzy  {store.fielddefs[name]}'
    # All dependencies present (an empty store knows only Time and Duration), same type hash.
    fresh = get_typestore(Stores.EMPTY)
    try:
        fresh.register(parsed)
        ours, jazzy = fresh.hash_rihs01(type_name), store.hash_rihs01(type_name)
    except Exception as exc:  # noqa: BLE001
        return f'incomplete definition: {type(exc).__name__}: {exc}'
    if ours != jazzy:
        return f'RIHS01 {ours} != Jazzy {jazzy}'
    return None


def summary(directory: Path) -> int:
    results: dict[str, str | None] = {}
    missing = []
    for file, phase in (('results_python.json', 'Python compare'), ('results_rust.json', 'Rust verify')):
        path = directory / file
        if path.exists():
            results.update(json.loads(path.read_text()))
        else:
            missing.append(f'{phase} phase produced no {path} (see its output above)')
    failed = [f'{k}: {v}' for k, v in sorted(results.items()) if v is not None] + missing
    passed = len(results) - (len(failed) - len(missing))
    if failed:
        print('cdr_interop MISMATCHES:', file=sys.stderr)
        for line in failed:
            print(f'  FAIL {line}', file=sys.stderr)
    print(f'cdr_interop: {passed} passed, {len(failed)} failed')
    return 1 if failed or not results else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('phase', choices=['compare', 'summary'])
    parser.add_argument('--dir', type=Path, required=True, help='exchange directory')
    args = parser.parse_args()
    return compare(args.dir) if args.phase == 'compare' else summary(args.dir)


if __name__ == '__main__':
    sys.exit(main())
