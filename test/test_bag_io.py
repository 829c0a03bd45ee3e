"""Bag I/O: exact round trips, what other readers see, rosbag2's own bags, splitting."""

from __future__ import annotations

import pathlib
import zlib

import numpy as np
import pytest
import yaml

from bag_builders import serialize, write_message
from ride_vibration.bag import BagWriter, SENSOR_DATA, encode_rows, open_bag
from ride_vibration.bag.msgdefs import jazzy_typestore
from ride_vibration.errors import RideVibrationError

SHARED = pathlib.Path(__file__).resolve().parents[2] / 'shared' / 'data' / 'rosbag2'
T0 = 1_700_000_000_123_456_789

MESSAGES = {
    '/carbody/accel/center': ('geometry_msgs/msg/AccelStamped', {
        'header': {'stamp': T0, 'frame_id': 'carbody_center'},
        'accel': {'linear': {'x': 0.1, 'y': -0.2, 'z': 0.3}, 'angular': {'z': 1e-9}}}),
    '/speed': ('geometry_msgs/msg/TwistStamped', {
        'header': {'stamp': T0, 'frame_id': 'base_link'}, 'twist': {'linear': {'x': 44.4}}}),
    '/track/vertical_irregularity': ('geometry_msgs/msg/PointStamped', {
        'header': {'stamp': T0, 'frame_id': 'track'}, 'point': {'x': 1234.5, 'z': -0.002}}),
    '/track/vertical_profile': ('sensor_msgs/msg/PointCloud2', {
        'header': {'stamp': T0, 'frame_id': 'track'}, 'height': 1, 'width': 2,
        'fields': [{'name': 'x', 'offset': 0, 'datatype': 8, 'count': 1},
                   {'name': 'z', 'offset': 8, 'datatype': 8, 'count': 1}],
        'point_step': 16, 'row_step': 32,
        'data': np.arange(32, dtype=np.uint8), 'is_dense': True}),
    '/ride_comfort': ('diagnostic_msgs/msg/DiagnosticArray', {
        'header': {'stamp': T0}, 'status': [
            {'level': 1, 'name': 'center', 'message': 'class 2', 'hardware_id': 'carbody',
             'values': [{'key': 'Cc_z', 'value': '0.31'}, {'key': 'Wz', 'value': '2.1'}]}]}),
    '/clock': ('rosgraph_msgs/msg/Clock', {'clock': T0}),
    '/note': ('std_msgs/msg/String', {'data': 'unicode: ζ_b — ok'}),
}


def write_all(path: pathlib.Path, **options) -> dict[str, list[bytes]]:
    """Write every message type three times; return the CDR bytes written per topic."""
    written: dict[str, list[bytes]] = {}
    with BagWriter(path, **options) as bag:
        for topic, (msgtype, value) in MESSAGES.items():
            bag.add_topic(topic, msgtype, SENSOR_DATA)
        for i in range(3):
            for topic, (msgtype, value) in MESSAGES.items():
                data = serialize(msgtype, value)
                bag.write(topic, T0 + i * 1_000_000 + len(written.get(topic, [])), data)
                written.setdefault(topic, []).append(data)
    return written


@pytest.mark.parametrize('compression', [None, 'zstd'])
def test_round_trip_of_every_type_is_exact(tmp_path, compression):
    written = write_all(tmp_path / 'bag', compression=compression)
    store = jazzy_typestore()
    with open_bag(tmp_path / 'bag') as bag:
        assert bag.report.problems == [] and bag.report.skipped_topics == {}
        assert {t: i.msgtype for t, i in bag.topics.items()} == {
            t: m for t, (m, _) in MESSAGES.items()}
        read: dict[str, list[bytes]] = {}
        last = 0
        for topic, stamp, msg in bag.messages():
            assert stamp >= last
            last = stamp
            read.setdefault(topic, []).append(bytes(store.serialize_cdr(
                msg, bag.topics[topic].msgtype)))
    assert read == written
    with open_bag(tmp_path / 'bag') as bag:
        comfort = [m for _, _, m in bag.messages(['/ride_comfort'])][0]
    assert comfort.status[0].values[1].value == '2.1'


def test_fast_rows_equal_the_typestore_byte_for_byte():
    stamps = np.array([0, 1, 999_999_999, T0, 2 ** 31 * 1_000_000_000 - 1], np.int64)
    cases = {
        'geometry_msgs/msg/AccelStamped': 'accel.linear.z',
        'geometry_msgs/msg/TwistStamped': 'twist.linear.x',
        'geometry_msgs/msg/PointStamped': 'point.z',
    }
    values = np.array([0.0, -1.5, 1e-300, np.pi, -np.inf])
    for msgtype, field in cases.items():
        for frame_id in ('', 'a', 'abc', 'abcd', 'carbody_center', 'z' * 9):
            rows = encode_rows(msgtype, stamps, {field: values}, frame_id=frame_id)
            for i, stamp in enumerate(stamps):
                parts = field.split('.')
                value: dict = {parts[-1]: values[i]}
                for part in reversed(parts[:-1]):
                    value = {part: value}
                value['header'] = {'stamp': int(stamp), 'frame_id': frame_id}
                assert rows[i].tobytes() == serialize(msgtype, value), (msgtype, frame_id, i)
    rows = encode_rows('rosgraph_msgs/msg/Clock', stamps, {})
    assert [r.tobytes() for r in rows] == [serialize('rosgraph_msgs/msg/Clock', {'clock': int(s)})
                                           for s in stamps]


def test_unknown_fields_and_types_are_refused():
    with pytest.raises(RideVibrationError, match='no field'):
        encode_rows('geometry_msgs/msg/AccelStamped', [0], {'accel.linear.w': [1.0]})
    with pytest.raises(RideVibrationError, match='not a fixed layout'):
        encode_rows('sensor_msgs/msg/PointCloud2', [0], {})
    with pytest.raises(RideVibrationError, match='unknown field'):
        serialize('geometry_msgs/msg/TwistStamped', {'twist': {'linear': {'q': 1}}})


def test_read_arrays_of_many_messages(tmp_path):
    count = 50_000
    stamps = T0 + np.arange(count, dtype=np.int64) * 1_000_000
    z = np.random.default_rng(1).normal(size=count)
    with BagWriter(tmp_path / 'bag', compression='zstd', chunk_size=64 * 1024) as bag:
        bag.add_topic('/a', 'geometry_msgs/msg/AccelStamped')
        bag.add_topic('/v', 'geometry_msgs/msg/TwistStamped')
        bag.write_rows('/a', stamps, encode_rows('geometry_msgs/msg/AccelStamped', stamps,
                                                 {'accel.linear.z': z}, 'carbody_center'))
        for i in range(0, count, 1000):  # another topic, different frame ids, one by one
            write_message(bag, '/v', int(stamps[i]), {
                'header': {'stamp': int(stamps[i]), 'frame_id': 'f' * (i % 7)},
                'twist': {'linear': {'x': i}}})
    with open_bag(tmp_path / 'bag') as bag:
        assert bag.topics['/a'].count == count
        a = bag.read_arrays('/a', ['header.stamp', 'accel.linear.z', 'header.stamp.sec'])
        v = bag.read_arrays('/v', ['twist.linear.x'])
        assert bag.duration == pytest.approx((count - 1) * 1e-3)
        with pytest.raises(RideVibrationError, match='string'):
            bag.read_arrays('/a', ['header.frame_id'])
        with pytest.raises(RideVibrationError, match='no topic'):
            bag.read_arrays('/nope', ['x'])
    np.testing.assert_array_equal(a['timestamp'], stamps)
    np.testing.assert_array_equal(a['header.stamp'], stamps)
    np.testing.assert_array_equal(a['header.stamp.sec'], stamps // 1_000_000_000)
    np.testing.assert_array_equal(a['accel.linear.z'], z)
    np.testing.assert_array_equal(v['twist.linear.x'], np.arange(0, count, 1000))


@pytest.mark.parametrize('compression', [None, 'zstd'])
def test_mcap_library_reads_our_bag(tmp_path, compression):
    pytest.importorskip('zstandard')
    from mcap.reader import make_reader
    written = write_all(tmp_path / 'bag', compression=compression)
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        channel = next(c for c in summary.channels.values()
                       if c.topic == '/carbody/accel/center')
        assert channel.metadata['topic_type_hash'] == jazzy_typestore().hash_rihs01(
            'geometry_msgs/msg/AccelStamped')
        assert yaml.safe_load(channel.metadata['offered_qos_profiles'])[0]['reliability'] \
            == 'best_effort'
        schema = summary.schemas[channel.schema_id]
        assert schema.name == 'geometry_msgs/msg/AccelStamped'
        assert b'\nMSG: std_msgs/Header\n' in schema.data
        assert summary.statistics.message_count == 3 * len(MESSAGES)
        assert 'rosbag2' in {m.name for m in summary.metadata_indexes}
        read: dict[str, list[bytes]] = {}
        for _, ch, message in reader.iter_messages(log_time_order=True):
            read.setdefault(ch.topic, []).append(message.data)
    assert read == written


@pytest.mark.slow  # 10 s in a loaded 2-core run
def test_rosbags_reader_reads_our_bag(tmp_path):
    from rosbags.rosbag2 import Reader
    written = write_all(tmp_path / 'bag', compression='zstd', split_size_bytes=1024,
                        chunk_size=512)
    store = jazzy_typestore()
    with Reader(tmp_path / 'bag') as reader:
        assert reader.message_count == 3 * len(MESSAGES)
        assert len(list((tmp_path / 'bag').glob('*.mcap'))) > 1
        read: dict[str, list[bytes]] = {}
        for connection, _, data in reader.messages():
            msg = store.deserialize_cdr(data, connection.msgtype)
            read.setdefault(connection.topic, []).append(
                bytes(store.serialize_cdr(msg, connection.msgtype)))
    assert read == written


def test_metadata_is_jazzy_version_9(tmp_path):
    write_all(tmp_path / 'bag')
    doc = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    info = doc['rosbag2_bagfile_information']
    assert list(info) == ['version', 'storage_identifier', 'duration', 'starting_time',
                          'message_count', 'topics_with_message_count', 'compression_format',
                          'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                          'ros_distro']
    assert (info['version'], info['storage_identifier'], info['ros_distro']) == (
        9, 'mcap', 'jazzy')
    assert info['starting_time'] == {'nanoseconds_since_epoch': T0}
    assert info['duration'] == {'nanoseconds': 2_000_000 + 2}
    assert info['message_count'] == 3 * len(MESSAGES)
    assert info['relative_file_paths'] == ['bag_0.mcap']
    assert info['files'][0]['message_count'] == 3 * len(MESSAGES)
    topic = info['topics_with_message_count'][0]
    assert topic['message_count'] == 3
    assert list(topic['topic_metadata']) == ['name', 'type', 'serialization_format',
                                             'offered_qos_profiles', 'type_description_hash']
    qos = topic['topic_metadata']['offered_qos_profiles'][0]
    assert qos['history'] == 'keep_last' and qos['reliability'] == 'best_effort'
    assert qos['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert topic['topic_metadata']['type_description_hash'].startswith('RIHS01_')


@pytest.mark.slow  # 7 s in a loaded 2-core run
def test_split_by_size_and_by_duration(tmp_path):
    stamps = T0 + np.arange(20_000, dtype=np.int64) * 1_000_000  # 20 s at 1 kHz
    rows = encode_rows('geometry_msgs/msg/AccelStamped', stamps,
                       {'accel.linear.z': np.arange(20_000.0)})
    for name, options in {'size': {'split_size_bytes': 500_000, 'chunk_size': 100_000},
                          'duration': {'split_duration_s': 4.0}}.items():
        path = tmp_path / name
        with BagWriter(path, **options) as bag:
            bag.add_topic('/a', 'geometry_msgs/msg/AccelStamped')
            bag.write_rows('/a', stamps[:10_000], rows[:10_000])
            for i in range(10_000, 20_000):
                bag.write('/a', int(stamps[i]), rows[i].tobytes())
        info = yaml.safe_load((path / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information']
        files = info['files']
        assert len(files) == len(info['relative_file_paths']) >= 4, name
        assert sum(f['message_count'] for f in files) == 20_000
        if name == 'duration':
            assert len(files) == 5
            assert all(f['duration']['nanoseconds'] <= 4e9 for f in files)
        else:
            sizes = [(path / f['path']).stat().st_size for f in files]
            assert max(sizes[:-1]) < 500_000 + 100_000 + 16 * 6_000 + 10_000  # + chunk, indexes
        with open_bag(path) as bag:
            z = bag.read_arrays('/a', ['accel.linear.z'])['accel.linear.z']
            assert [t for _, t, _ in bag.messages()] == stamps.tolist()
        np.testing.assert_array_equal(z, np.arange(20_000.0))


def test_writer_refuses_an_existing_bag_and_unknown_topics(tmp_path):
    (tmp_path / 'bag').mkdir()
    with pytest.raises(RideVibrationError, match='exists already'):
        BagWriter(tmp_path / 'bag').open()
    with BagWriter(tmp_path / 'new') as bag:
        with pytest.raises(RideVibrationError, match='not added'):
            bag.write('/x', 0, b'')
        with pytest.raises(RideVibrationError, match='unknown message type'):
            bag.add_topic('/y', 'nope_msgs/msg/Nothing')


def test_unknown_types_decode_from_the_schema_or_are_reported(tmp_path):
    definition = 'float64 level\nstring label\n'
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/custom', 'my_pkg/msg/Gauge', msgdef=('ros2msg', definition), rihs01='')
        bag.add_topic('/broken', 'my_pkg/msg/Broken', msgdef=('ros2msg', 'flot64 x y z ['),
                      rihs01='')
        data = b'\x00\x01\x00\x00' + np.float64(2.5).tobytes() + b'\x03\x00\x00\x00ok\x00'
        bag.write('/custom', 5, data)
        bag.write('/broken', 6, b'\x00\x01\x00\x00')
    with open_bag(tmp_path / 'bag') as bag:
        assert '/broken' in bag.report.skipped_topics
        messages = list(bag.messages())
        assert [(t, s) for t, s, _ in messages] == [('/custom', 5)]
        assert (messages[0][2].level, messages[0][2].label) == (2.5, 'ok')
        assert bag.read_arrays('/custom', ['level'])['level'].tolist() == [2.5]
        with pytest.raises(RideVibrationError, match='cannot be decoded'):
            list(bag.messages(['/broken']))
        assert [t for t, _, _ in bag.raw_messages(['/broken'])] == ['/broken']


def shared_bag(name: str) -> pathlib.Path:
    path = SHARED / name
    if not (path / 'metadata.yaml').exists():
        pytest.skip(f'shared rosbag2 test bag {path} is absent')
    return path


@pytest.mark.parametrize('name', ['talker', 'wbag'])
def test_bags_written_by_rosbag2_read(name):
    path = shared_bag(name)
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    expected = {t['topic_metadata']['name']: t['message_count']
                for t in meta['topics_with_message_count']}
    with open_bag(path) as bag:
        assert {t: i.count for t, i in bag.topics.items()} == expected
        assert bag.report.problems == [] and bag.report.recovered_files == []
        assert len(bag._files) == len(meta['relative_file_paths'])
        messages = list(bag.messages())
        assert len(messages) == meta['message_count']
        stamps = [t for _, t, _ in messages]
        assert stamps == sorted(stamps)
        counts: dict[str, int] = {}
        for topic, _, _ in messages:
            counts[topic] = counts.get(topic, 0) + 1
        assert counts == {t: n for t, n in expected.items() if n}
        if name == 'talker':
            assert bag.topics['/rosout'].qos[0].durability == 'transient_local'
            assert bag.topics['/rosout'].qos[0].lifespan == (10, 0)
            texts = [m.data for t, _, m in messages if t == '/topic']
            assert texts[0].startswith('Hello, world!')
            logs = [m for t, _, m in messages if t == '/rosout']
            assert logs[0].msg and logs[0].name
        else:
            stamps = bag.read_arrays('AAA', [])['timestamp']
            assert stamps.size == expected['AAA'] and np.all(np.diff(stamps) >= 0)


TAGGED = 'string label\nuint8 flag\nfloat64 value\nint16 tail\n'  # 'a', 'bb': one size, 2 layouts


def tagged_store():
    """Return a Jazzy typestore that knows my_pkg/msg/Tagged."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(TAGGED, 'my_pkg/msg/Tagged'))
    return store


def write_mixed(path: pathlib.Path, **options) -> None:
    """Write fixed-size rows of several frame ids, variable-size and variable-layout messages."""
    store = tagged_store()
    tagged = store.types['my_pkg/msg/Tagged']
    accel = 'geometry_msgs/msg/AccelStamped'
    with BagWriter(path, **options) as bag:
        bag.add_topic('/a', accel)
        bag.add_topic('/b', accel)
        bag.add_topic('/v', 'geometry_msgs/msg/TwistStamped')
        bag.add_topic('/t', 'my_pkg/msg/Tagged', msgdef=('ros2msg', TAGGED), rihs01='')
        t = T0
        for block, frame_id in enumerate(['', 'a', 'carbody_center', 'z' * 9, 'carbody_front']):
            stamps = t + np.arange(300, dtype=np.int64) * 1000
            for topic in ('/a', '/b'):
                z = np.sin(stamps / 1e9) + (topic == '/b')
                bag.write_rows(topic, stamps, encode_rows(accel, stamps, {'accel.linear.z': z},
                                                          frame_id + topic[1] * block))
            for i in range(40):  # another topic, a frame id of another length each message
                write_message(bag, '/v', t + i, {
                    'header': {'stamp': t + i, 'frame_id': 'f' * i},
                    'twist': {'linear': {'x': float(i)}}})
            for i in range(200):  # one record length, the flag at two offsets
                label = ('a', 'bb', 'xyzzy')[i % 2 if block % 2 else i % 3]
                msg = tagged(label=label, flag=i % 256, value=i / 7, tail=-i)
                bag.write('/t', t + i, bytes(store.serialize_cdr(msg, 'my_pkg/msg/Tagged')))
            t += 10 ** 9


FIELDS = {'/a': ['header.stamp', 'accel.linear.z', 'accel.angular.x'],
          '/b': ['accel.linear.z', 'header.stamp.nanosec'],
          '/v': ['header.stamp', 'twist.linear.x'], '/t': ['flag', 'value', 'tail']}


def field(msg, path: str):
    """Return a typestore message's field at a dotted path (a Time as int ns)."""
    for part in path.split('.'):
        msg = getattr(msg, part)
    return msg.sec * 10 ** 9 + msg.nanosec if hasattr(msg, 'nanosec') else msg


def expected_columns(bag) -> dict[str, dict[str, list]]:
    """Return FIELDS of every message as the typestore deserializer reads them."""
    columns: dict[str, dict[str, list]] = {t: {'timestamp': []} for t in FIELDS}
    for topic, stamp, msg in bag.messages():
        columns[topic]['timestamp'].append(stamp)
        for path in FIELDS[topic]:
            columns[topic].setdefault(path, []).append(field(msg, path))
    return columns


@pytest.mark.parametrize('compression', [None, 'zstd'])
def test_columns_equal_the_typestore_on_mixed_sizes_and_layouts(tmp_path, compression):
    write_mixed(tmp_path / 'bag', compression=compression, chunk_size=8 * 1024)
    with open_bag(tmp_path / 'bag') as bag:
        expected = expected_columns(bag)
        every = bag.read_arrays_many(FIELDS)
        one_by_one = {topic: bag.read_arrays(topic, fields) for topic, fields in FIELDS.items()}
    path = tmp_path / 'bag' / 'bag_0.mcap'
    path.write_bytes(path.read_bytes()[:-40])  # no footer: chunks without message indexes
    with pytest.warns(UserWarning, match='streaming scan'):
        bag = open_bag(tmp_path / 'bag')
    with bag:
        scanned = bag.read_arrays_many(FIELDS)
    for read in (every, one_by_one, scanned):
        assert list(read) == list(FIELDS)
        for topic, fields in FIELDS.items():
            assert list(read[topic]) == ['timestamp', *fields]
            for name, column in read[topic].items():
                assert column.tolist() == expected[topic][name], (topic, name)
    assert every['/a']['header.stamp'].dtype == np.int64
    assert every['/t']['flag'].dtype == np.uint8 and every['/t']['tail'].dtype == np.int16


def test_one_pass_answers_its_topics_from_one_read_and_reads_the_others(tmp_path, monkeypatch):
    import ride_vibration.bag.reader as reader
    write_mixed(tmp_path / 'bag', compression='zstd', chunk_size=8 * 1024)
    chunks = []
    read_chunk = reader.read_chunk
    monkeypatch.setattr(reader, 'read_chunk', lambda *a: chunks.append(1) or read_chunk(*a))
    with open_bag(tmp_path / 'bag') as bag:
        expected = expected_columns(bag)
        with bag.one_pass({'/a': FIELDS['/a'], '/v': FIELDS['/v'], '/absent': ['x']}):
            held = len(chunks)
            inside = {'/a': bag.read_arrays('/a', FIELDS['/a'][1:]),
                      '/v': bag.read_arrays_many({'/v': FIELDS['/v']})['/v']}
            assert len(chunks) == held   # answered from the one read
            inside['/t'] = bag.read_arrays('/t', FIELDS['/t'])
            assert len(chunks) > held    # not held: read
            with pytest.raises(RideVibrationError, match='no topic'):
                bag.read_arrays('/absent', ['x'])
        after = len(chunks)
        bag.read_arrays('/a', FIELDS['/a'])
        assert len(chunks) > after       # the block's columns are gone after it
    for topic, read in inside.items():
        fields = FIELDS[topic][1:] if topic == '/a' else FIELDS[topic]
        assert list(read) == ['timestamp', *fields]
        for name, column in read.items():
            assert column.tolist() == expected[topic][name], (topic, name)


def test_strided_and_gathered_reads_are_equal():
    from ride_vibration.bag.cdr import decode_columns
    accel = 'geometry_msgs/msg/AccelStamped'
    store = tagged_store()
    stamps = T0 + np.arange(500, dtype=np.int64) * 999_999
    accel_rows = encode_rows(accel, stamps, {'accel.linear.z': np.cos(stamps / 1e9)}, 'c_c')
    tagged = store.types['my_pkg/msg/Tagged']
    messages = [tagged(label='a' * (1 + i % 2), flag=i % 200, value=-i / 3, tail=i)
                for i in range(500)]
    tagged_rows = [bytes(store.serialize_cdr(m, 'my_pkg/msg/Tagged')) for m in messages]
    gaps = np.random.default_rng(3).integers(0, 9, 500)
    cases = {accel: ([r.tobytes() for r in accel_rows], ['accel.linear.z', 'header.stamp']),
             'my_pkg/msg/Tagged': (tagged_rows, ['tail', 'flag', 'value'])}
    for msgtype, (rows, fields) in cases.items():
        expected = [store.deserialize_cdr(row, msgtype) for row in rows]
        packed = np.frombuffer(b''.join(rows), np.uint8)
        size = len(rows[0])
        assert all(len(row) == size for row in rows)
        scattered = b''.join(bytes(int(gap)) + row for gap, row in zip(gaps, rows))
        starts = np.cumsum(gaps) + np.arange(500) * size
        reads = [decode_columns(packed, range(0, packed.size, size), msgtype, fields, store,
                                size),
                 decode_columns(packed, np.arange(500) * size, msgtype, fields, store),
                 decode_columns(np.frombuffer(scattered, np.uint8), starts, msgtype, fields,
                                store, np.full(500, size)),
                 decode_columns(np.frombuffer(scattered, np.uint8), starts, msgtype, fields,
                                store)]
        for read in reads:
            for name in fields:
                assert read[name].tolist() == [field(m, name) for m in expected], name


def test_zstd_chunks_are_checked(tmp_path):
    from backports import zstd

    from ride_vibration.bag import mcap_contents, mcap_records
    from ride_vibration.bounded_file import BoundedFile
    records = bytes(range(256)) * 1000
    crc = zlib.crc32(records)
    frames = zstd.compress(records[:100_000]) + zstd.compress(records[100_000:])
    assert mcap_records.decompress(frames, 'zstd', len(records), crc) == records
    with pytest.raises(mcap_records.McapFormatError, match='holds'):
        mcap_records.decompress(frames, 'zstd', len(records) - 1, crc)
    with pytest.raises(mcap_records.McapFormatError, match='CRC'):  # no frame checksum: the CRC
        mcap_records.decompress(zstd.compress(records), 'zstd', len(records), crc ^ 1)
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk
    write_all(tmp_path / 'bag', compression='zstd')
    path = tmp_path / 'bag' / 'bag_0.mcap'
    with open(path, 'rb') as f:
        ref = mcap_contents.read_summary(BoundedFile(f, path.stat().st_size)).chunks[0]
        f.seek(ref.chunk_start_offset + 9)
        chunk = Chunk.read(ReadDataStream(f))
    size, crc = chunk.uncompressed_size, chunk.uncompressed_crc
    frame = bytearray(chunk.data)
    assert frame[4] & 0x04  # the frame header's checksum flag
    frame[-1] ^= 1
    with pytest.raises(mcap_records.McapFormatError, match='checksum'):
        mcap_records.decompress(bytes(frame), 'zstd', size, crc)


def test_schemas_and_channels_are_placed_as_rosbag2_places_them(tmp_path):
    """
    As the C++ mcap writer under rosbag2's MCAP plugin (``McapWriter::write``) does it.

    A channel's schema and channel records go into the chunk that holds its first message,
    just before it, once a file; the summary repeats them, then statistics, chunk indexes,
    metadata index (the order of that writer's ``close``).
    """
    from mcap.records import Channel, Chunk, ChunkIndex, MetadataIndex, Schema, Statistics
    from mcap.stream_reader import StreamReader, breakup_chunk
    write_all(tmp_path / 'bag', split_size_bytes=1024, chunk_size=512)
    files = sorted((tmp_path / 'bag').glob('*.mcap'))
    assert len(files) > 1
    for path in files:
        with open(path, 'rb') as f:
            records = list(StreamReader(f, emit_chunks=True).records)
        data_end = next(i for i, r in enumerate(records) if type(r).__name__ == 'DataEnd')
        seen: set[int] = set()
        for chunk in (r for r in records[:data_end] if isinstance(r, Chunk)):
            inner = breakup_chunk(chunk)
            for i, record in enumerate(inner):
                if hasattr(record, 'channel_id') and record.channel_id not in seen:
                    channel, schema = inner[i - 1], inner[i - 2]
                    assert isinstance(channel, Channel) and channel.id == record.channel_id
                    assert isinstance(schema, Schema) and schema.id == channel.schema_id
                    seen.add(record.channel_id)
        assert not any(isinstance(r, (Schema, Channel)) for r in records[:data_end])
        kinds = []
        for record in records[data_end + 1:]:
            kind = type(record)
            if kind in (Schema, Channel, Statistics, ChunkIndex, MetadataIndex) and (
                    not kinds or kinds[-1] is not kind):
                kinds.append(kind)
        assert kinds == [Schema, Channel, Statistics, ChunkIndex, MetadataIndex]
