"""The rosbag2 ``metadata.yaml``: written as Jazzy writes it (version 9), read in any version."""

from __future__ import annotations

import dataclasses
import os
import pathlib
from typing import Any

import yaml

from ride_vibration import safe_yaml
from ride_vibration.bag.qos import dump_qos, parse_qos
from ride_vibration.errors import RideVibrationError
from ride_vibration.qos_profile import QosProfile

VERSION = 9
ROS_DISTRO = 'jazzy'
FILE_NAME = 'metadata.yaml'


@dataclasses.dataclass
class TopicInfo:
    """A topic of a bag: its type, message count and the QoS its publishers offered."""

    name: str
    msgtype: str
    count: int = 0
    qos: list[QosProfile] = dataclasses.field(default_factory=list)
    serialization_format: str = 'cdr'
    type_hash: str = ''


@dataclasses.dataclass
class FileInfo:
    """One storage file of a bag."""

    path: str
    start_ns: int
    duration_ns: int
    count: int


@dataclasses.dataclass
class BagMetadata:
    """The contents of a bag's metadata.yaml."""

    version: int
    storage_identifier: str
    start_ns: int
    duration_ns: int
    count: int
    topics: list[TopicInfo]
    relative_file_paths: list[str]
    files: list[FileInfo]
    compression_format: str = ''
    compression_mode: str = ''
    custom_data: dict[str, str] | None = None
    ros_distro: str = ROS_DISTRO


def to_dict(meta: BagMetadata) -> dict[str, Any]:
    """Return the ``rosbag2_bagfile_information`` mapping, keys in rosbag2's order."""
    return {
        'version': VERSION,
        'storage_identifier': meta.storage_identifier,
        'duration': {'nanoseconds': meta.duration_ns},
        'starting_time': {'nanoseconds_since_epoch': meta.start_ns},
        'message_count': meta.count,
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': t.name,
                'type': t.msgtype,
                'serialization_format': t.serialization_format,
                'offered_qos_profiles': dump_qos(t.qos),
                'type_description_hash': t.type_hash,
            },
            'message_count': t.count,
        } for t in meta.topics],
        'compression_format': meta.compression_format,
        'compression_mode': meta.compression_mode,
        'relative_file_paths': list(meta.relative_file_paths),
        'files': [{
            'path': f.path,
            'starting_time': {'nanoseconds_since_epoch': f.start_ns},
            'duration': {'nanoseconds': f.duration_ns},
            'message_count': f.count,
        } for f in meta.files],
        'custom_data': meta.custom_data or None,
        'ros_distro': meta.ros_distro,
    }


def dump(meta: BagMetadata) -> str:
    """Return the YAML text of the bagfile information (the MCAP ``rosbag2`` record's form)."""
    return yaml.safe_dump(to_dict(meta), default_flow_style=False, sort_keys=False)


def write(directory: os.PathLike | str, meta: BagMetadata) -> None:
    """Write ``metadata.yaml`` into ``directory`` atomically."""
    path = pathlib.Path(directory) / FILE_NAME
    text = yaml.safe_dump({'rosbag2_bagfile_information': to_dict(meta)},
                          default_flow_style=False, sort_keys=False)
    tmp = path.with_suffix('.yaml.tmp')
    tmp.write_text(text, encoding='utf-8')
    os.replace(tmp, path)


def _ns(node: Any, key: str, where: str) -> int:
    if not isinstance(node, dict) or key not in node:
        raise RideVibrationError(f'{where}: missing or bad {key!r}')
    return safe_yaml.finite_int(node[key], f'{where}: {key}', -2 ** 63)


def _count(node: dict, key: str, where: str) -> int:
    return safe_yaml.finite_int(node.get(key, 0), f'{where}: {key}')


def _text(node: dict, key: str, default: str = '') -> str:
    value = node.get(key, default)
    if isinstance(value, (dict, list)):
        raise TypeError(f'{key} is not a string')
    return '' if value is None else str(value)


def parse(text: str, where: str) -> BagMetadata:
    """Parse a metadata.yaml of any rosbag2 version (1 to 9); ``where`` names it in errors."""
    doc = safe_yaml.load(text, where)
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise RideVibrationError(f'{where}: no rosbag2_bagfile_information mapping')
    try:
        version = safe_yaml.finite_int(info.get('version', 1), f'{where}: version')
        topics = []
        for entry in info.get('topics_with_message_count') or []:
            topic = entry['topic_metadata']
            try:
                qos = parse_qos(topic.get('offered_qos_profiles'))
            except RideVibrationError as err:
                raise RideVibrationError(f'{where}: topic {_text(topic, "name")[:80]!r}: '
                                         f'{err}') from None
            topics.append(TopicInfo(
                name=_text(topic, 'name'), msgtype=_text(topic, 'type'),
                count=_count(entry, 'message_count', where), qos=qos,
                serialization_format=_text(topic, 'serialization_format', 'cdr'),
                type_hash=_text(topic, 'type_description_hash')))
        files = [FileInfo(_text(f, 'path'),
                          _ns(f.get('starting_time'), 'nanoseconds_since_epoch', where),
                          _ns(f.get('duration'), 'nanoseconds', where),
                          _count(f, 'message_count', where))
                 for f in info.get('files') or []]
        custom = info.get('custom_data')
        paths = info.get('relative_file_paths') or []
        if not isinstance(paths, list) or not all(isinstance(p, str) for p in paths):
            raise TypeError('relative_file_paths is not a list of names')
        return BagMetadata(
            version=version,
            storage_identifier=_text(info, 'storage_identifier'),
            start_ns=_ns(info.get('starting_time') or {}, 'nanoseconds_since_epoch', where),
            duration_ns=_ns(info.get('duration') or {}, 'nanoseconds', where),
            count=_count(info, 'message_count', where),
            topics=topics,
            relative_file_paths=list(paths),
            files=files,
            compression_format=_text(info, 'compression_format'),
            compression_mode=_text(info, 'compression_mode'),
            custom_data={str(k): str(v) for k, v in custom.items()} if isinstance(
                custom, dict) else None,
            ros_distro=_text(info, 'ros_distro'),
        )
    except RideVibrationError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise RideVibrationError(f'{where}: malformed bag metadata ({type(err).__name__}: '
                                 f'{str(err)[:80]})') from None
