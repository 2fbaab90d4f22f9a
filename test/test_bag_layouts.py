"""
Every valid MCAP layout is read: real rosbag2 bags, and files written by the mcap library.

The real bags are those of ``../shared/bags`` (rosbag2's own test resources, written by
libmcap and mcap-go); their per-topic counts must equal what the mcap library's
StreamReader counts. The other files are written here with ``mcap.writer.Writer``,
``mcap_ros2.writer`` or the library's record classes, one per layout variant: Schema and
Channel records inside chunks, at the top level or only in the summary; chunked or not;
zstd, lz4 or no compression; with or without message indexes, summary, statistics, CRCs;
with attachments and metadata; split bags; service-event topics; 0 messages.
"""

import collections
import contextlib
import io
from pathlib import Path
import shutil
import struct

from mcap.data_stream import RecordBuilder
from mcap.reader import make_reader
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message,
                          MessageIndex, Schema, Statistics)
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer
import mcap_ros2.writer
import numpy as np
import pytest
import yaml

from fsmc_ros import cli
from fsmc_ros.bag import BagError, BagReader, cdr, read_arrays, recover
from fsmc_ros.bag.mcap_io import MAGIC
from fsmc_ros.bag.msgdefs import schema_text

BAGS = Path(__file__).resolve().parents[2] / 'shared' / 'bags'
NEEDS_BAGS = pytest.mark.skipif(not BAGS.is_dir(),
                                reason=f'the shared rosbag2 test bags are not at {BAGS}')
SHARED = {  # the counts of ../shared/bags/README.md
    'talker': {'/rosout': 10, '/topic': 10, '/parameter_events': 0},
    'wbag': {'AAA': 804, 'BBB': 742, 'CCC': 742, 'DDD': 753, 'EEE': 804, 'FFF': 772,
             'GGG': 731, 'HHH': 726},
    'cdr_test': {'/test_topic': 3, '/array_topic': 4},
    'bag_with_topics_and_service_events': {
        '/test_topic1': 1, '/test_topic2': 1, '/test_service1/_service_event': 4,
        '/test_service2/_service_event': 4, '/events/write_split': 0},
    'test_bag_for_seek': {'topic1': 5},
}
T0 = 1_700_000_000_000_000_000  # [ns]
TWIST = 'geometry_msgs/msg/Twist'
STRING = 'std_msgs/msg/String'


def run_main(argv):
    """Run ``fsmc`` in-process; return (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def library_counts(path):
    """Messages per topic as the mcap library's StreamReader counts them (all files)."""
    files = sorted(Path(path).glob('*.mcap')) if Path(path).is_dir() else [Path(path)]
    channels, counts = {}, collections.Counter()
    for file in files:
        channels.clear()
        with open(file, 'rb') as stream:
            for record in StreamReader(stream).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                    counts.setdefault(record.topic, 0)
                elif isinstance(record, Message):
                    counts[channels[record.channel_id]] += 1
    return dict(counts)


def counts_of(reader):
    return {name: info.count for name, info in reader.topics.items()}


# -- the real bags ------------------------------------------------------------------------

@NEEDS_BAGS
@pytest.mark.parametrize('name', sorted(SHARED))
def test_shared_bag_counts_equal_the_mcap_library(name):
    path = BAGS / name
    expected = SHARED[name]
    lib = library_counts(path)
    assert {k: v for k, v in lib.items() if v} == {k: v for k, v in expected.items() if v}
    for tolerant in (False, True):
        with BagReader(path, tolerant=tolerant) as reader:
            assert counts_of(reader) == expected
            msgs = list(reader.messages())
        assert len(msgs) == sum(expected.values())
        assert [m[3] for m in msgs] == sorted(m[3] for m in msgs)
    code, out, err = run_main(['bag', 'info', path])
    assert code == 0, err
    for topic, count in expected.items():
        if topic.endswith('/_service_event'):
            service = topic[:-len('/_service_event')]
            assert f'Service: {service} | Type: test_msgs/srv/BasicTypes | ' \
                f'Event Count: {count} | Serialization Format: cdr' in out
        else:
            assert f'Topic: {topic} | ' in out and f'| Count: {count} |' in out
    assert f'Messages:          {sum(v for k, v in expected.items() if "_service" not in k)}' \
        in out


@NEEDS_BAGS
@pytest.mark.parametrize('name,topic', [('cdr_test', '/test_topic'),
                                        ('cdr_test', '/array_topic'),
                                        ('test_bag_for_seek', 'topic1'),
                                        ('talker', '/topic'), ('talker', '/rosout')])
def test_shared_bag_values_equal_mcap_ros2(name, topic):
    """Every message decoded from the schema in the file equals mcap_ros2's decoding."""
    from mcap_ros2.decoder import DecoderFactory
    theirs = []
    for file in sorted((BAGS / name).glob('*.mcap')):
        with open(file, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            theirs += [d for _, _, _, d in reader.iter_decoded_messages(topics=[topic])]
    with BagReader(BAGS / name) as reader:
        info = reader.topics[topic]
        from fsmc_ros.bag.msgdefs import fields_from_schema, normalize_type
        defs = fields_from_schema(info.type, info.definition)
        ours = [cdr.decode(info.type, m[2], defs.__getitem__)
                for m in reader.messages([topic])]
        arrays = read_arrays(reader, [topic])[topic]
    assert len(ours) == len(theirs) == len(arrays['t']) > 0

    def same(mine, obj, type_name):
        for field in defs[normalize_type(type_name)]:
            a, b = mine[field.name], getattr(obj, field.name)
            if field.base in defs:
                items = zip(a, b) if field.array is not None else [(a, b)]
                for x, y in items:
                    same(x, y, field.base)
            elif isinstance(a, np.ndarray):
                b = np.frombuffer(b, np.uint8) if isinstance(b, bytes) \
                    else np.array(list(b), dtype=a.dtype)
                assert np.array_equal(a, b), field.name
            else:
                b = b[0] if isinstance(b, bytes) else b
                assert a == b or (a != a and b != b), field.name

    for mine, obj in zip(ours, theirs):
        same(mine, obj, info.type)
    # the columnar decode reads the same numbers
    for key, values in arrays.items():
        if key in ('t', 'publish_time', 'stamp'):
            continue
        column = []
        for msg in ours:
            value = msg
            for part in key.split('.'):
                value = value[int(part)] if isinstance(value, list) else value[part]
            column.append(value)
        assert np.array_equal(values, np.asarray(column, dtype=float), equal_nan=True), key


def reencoded(src, dst, encoding):
    """Copy an MCAP file record by record with every channel's message encoding replaced."""
    schemas, channels = {}, {}
    with open(src, 'rb') as stream, open(dst, 'wb') as out:
        writer = Writer(out)
        writer.start(profile='ros2', library='test')
        for record in StreamReader(stream).records:
            if isinstance(record, Schema):
                schemas[record.id] = writer.register_schema(record.name, record.encoding,
                                                            record.data)
            elif isinstance(record, Channel):
                channels[record.id] = writer.register_channel(
                    record.topic, encoding, schemas[record.schema_id], record.metadata)
            elif isinstance(record, Message):
                writer.add_message(channels[record.channel_id], record.log_time, record.data,
                                   record.publish_time, record.sequence)
        writer.finish()


def wrong_rmw_test(tmp_path):
    """rosbag2's wrong_rmw_test bag: its cdr_test with the encoding 'wrong_format'."""
    bag = tmp_path / 'wrong_rmw_test'
    bag.mkdir()
    reencoded(BAGS / 'cdr_test' / 'cdr_test_0.mcap', bag / 'wrong_rmw_test_0.mcap',
              'wrong_format')
    text = (BAGS / 'cdr_test' / 'metadata.yaml').read_text()
    (bag / 'metadata.yaml').write_text(
        text.replace('serialization_format: cdr', 'serialization_format: wrong_format')
        .replace('cdr_test_0.mcap', 'wrong_rmw_test_0.mcap'))
    return bag


@NEEDS_BAGS
def test_bag_info_lists_an_encoding_it_cannot_decode(tmp_path):
    """Like ros2 bag info: topics, types, counts and the encoding; decoding refuses."""
    bag = wrong_rmw_test(tmp_path)
    code, out, err = run_main(['bag', 'info', bag])
    assert code == 0, err
    assert 'Messages:          7' in out
    for topic, type_name, count in (('/array_topic', 'test_msgs/msg/Arrays', 4),
                                    ('/test_topic', 'test_msgs/msg/BasicTypes', 3)):
        assert f'Topic: {topic} | Type: {type_name} | Count: {count} | ' \
            'Serialization Format: wrong_format' in out
    with BagReader(bag) as reader:
        assert counts_of(reader) == SHARED['cdr_test']
        for read in (lambda: list(reader.messages()),
                     lambda: list(reader.messages(['/test_topic'])),
                     lambda: read_arrays(reader, ['/array_topic'])):
            with pytest.raises(BagError, match="message encoding 'wrong_format'"):
                read()
        assert read_arrays(reader) == {}  # all topics: those it can decode, none here
    with pytest.raises(BagError, match="message encoding 'wrong_format'"):
        recover(bag, tmp_path / 'copy')  # the copy would call the bytes cdr


def test_analyze_refuses_an_encoding_it_cannot_decode_with_one_line(tmp_path):
    code, _, err = run_main(['sim', '--duration', '0.2', '--dt', '0.01', '--out',
                             tmp_path / 'sim'])
    assert code == 0, err
    bag = tmp_path / 'odd.mcap'
    reencoded(tmp_path / 'sim' / 'sim_0.mcap', bag, 'wrong_format')
    code, out, err = run_main(['bag', 'info', bag])
    assert code == 0 and 'Topic: /odom | Type: nav_msgs/msg/Odometry | Count: 21 | ' \
        'Serialization Format: wrong_format' in out, err
    code, out, err = run_main(['analyze', bag])
    assert code == 2 and err.startswith('fsmc: error: ') and err.count('\n') == 1, err
    assert "message encoding 'wrong_format'" in err


@NEEDS_BAGS
def test_shared_split_bag_reads_all_files_and_recovers(tmp_path):
    counts = recover(BAGS / 'wbag', tmp_path / 'copy')
    assert counts == SHARED['wbag']
    with BagReader(tmp_path / 'copy') as reader:
        assert counts_of(reader) == SHARED['wbag']


# -- files written by the mcap library, one per layout ----------------------------------

def sample_messages(n=60):
    """(topic, type, cdr bytes, log time) of two topics, with a Twist value per index."""
    out = []
    for i in range(n):
        out.append(('/cmd_vel', TWIST, cdr.encode(TWIST, {'linear': {'x': float(i)}}),
                    T0 + i * 10_000_000))
        if i % 3 == 0:
            out.append(('/chatter', STRING, cdr.encode(STRING, {'data': f'hello {i}'}),
                        T0 + i * 10_000_000 + 1))
    return out


VARIANTS = {
    'zstd chunks, all indexes': {},
    'lz4 chunks': {'compression': CompressionType.LZ4},
    'uncompressed chunks': {'compression': CompressionType.NONE},
    'no message indexes': {'index_types': IndexType.CHUNK | IndexType.METADATA},
    'no indexes at all': {'index_types': IndexType.NONE},
    'no statistics': {'use_statistics': False},
    'no summary offsets': {'use_summary_offsets': False},
    'schemas and channels only in chunks': {'repeat_channels': False,
                                            'repeat_schemas': False},
    'no summary at all': {'repeat_channels': False, 'repeat_schemas': False,
                          'use_statistics': False, 'index_types': IndexType.NONE,
                          'use_summary_offsets': False},
    'unchunked': {'use_chunking': False},
    'unchunked, no summary': {'use_chunking': False, 'repeat_channels': False,
                              'repeat_schemas': False, 'use_statistics': False,
                              'index_types': IndexType.NONE},
    'no CRCs': {'enable_crcs': False},
    'data CRC': {'enable_data_crcs': True},
    'small chunks': {'chunk_size': 200},
}


def write_library_file(path, msgs, attachments=True, **options):
    """Write ``msgs`` with mcap.writer.Writer and the given options (+ metadata)."""
    with open(path, 'wb') as stream:
        writer = Writer(stream, **options)
        writer.start(profile='ros2', library='test')
        ids = {}
        for topic, type_name, _, _ in msgs:
            if topic not in ids:
                schema = writer.register_schema(type_name, 'ros2msg',
                                                schema_text(type_name).encode())
                ids[topic] = writer.register_channel(topic, 'cdr', schema, {
                    'offered_qos_profiles': '- history: 1\n  depth: 10\n  reliability: 1\n'
                                            '  durability: 2\n'})
        writer.add_metadata('site', {'robot': 'base1'})
        for seq, (topic, _, data, log_time) in enumerate(msgs):
            writer.add_message(ids[topic], log_time, data, log_time, seq)
            if attachments and seq == len(msgs) // 2:
                writer.add_attachment(T0, T0, 'calib.yaml', 'text/yaml', b'k: 1\n')
        writer.finish()


def assert_reads(path, msgs):
    for tolerant in (False, True):
        with BagReader(path, tolerant=tolerant) as reader:
            got = [(m[0], bytes(m[2]), m[3]) for m in reader.messages()]
            expected = sorted([(t, d, lt) for t, _, d, lt in msgs], key=lambda m: m[2])
            assert got == expected, tolerant
            assert counts_of(reader) == library_counts(path)
            cmd = read_arrays(reader, ['/cmd_vel'])['/cmd_vel']
            assert np.array_equal(cmd['v'], np.arange(60.0))
            assert ('site', {'robot': 'base1'}) in reader.metadata_records
            assert reader.topics['/cmd_vel'].qos[0]['reliability'] == 'reliable'
            assert reader.topics['/cmd_vel'].qos[0]['durability'] == 'volatile'


@pytest.mark.parametrize('variant', sorted(VARIANTS))
def test_mcap_library_layouts_are_read(tmp_path, variant):
    msgs = sample_messages()
    path = tmp_path / 'v.mcap'
    write_library_file(path, msgs, **VARIANTS[variant])
    assert_reads(path, msgs)
    code, out, err = run_main(['bag', 'info', path])
    assert code == 0 and '| Count: 60 |' in out and '| Count: 20 |' in out, err


# The conformance matrix of the summary's repeated records: rosbag2 and the mcap writers
# may repeat the channels, the schemas, both or neither in the summary (conformance
# variants rch, rsh); a record that is not repeated is only in the data section (inside
# the chunks of a chunked file).
SUMMARY_LAYOUTS = {
    'unchunked': {'use_chunking': False},
    'chunked, no indexes': {'index_types': IndexType.NONE},
    'chunked, chunk and message indexes': {},
    'small chunks, chunk and message indexes': {'chunk_size': 200},  # 28 chunks
}
REPEATED = {'neither': (False, False), 'rch': (True, False), 'rsh': (False, True),
            'rch-rsh': (True, True)}


@pytest.mark.parametrize('repeated', sorted(REPEATED))
@pytest.mark.parametrize('layout', sorted(SUMMARY_LAYOUTS))
def test_summary_repeating_channels_or_schemas_or_neither(tmp_path, layout, repeated):
    msgs = sample_messages()
    path = tmp_path / 'r.mcap'
    channels, schemas = REPEATED[repeated]
    write_library_file(path, msgs, repeat_channels=channels, repeat_schemas=schemas,
                       **SUMMARY_LAYOUTS[layout])
    with open(path, 'rb') as stream:  # the file has the layout it is meant to have
        summary = make_reader(stream).get_summary()
    assert bool(summary.channels) == channels and bool(summary.schemas) == schemas
    assert_reads(path, msgs)
    code, out, err = run_main(['bag', 'info', path])
    assert code == 0 and 'Topic: /cmd_vel | Type: geometry_msgs/msg/Twist | Count: 60' in out \
        and 'Topic: /chatter | Type: std_msgs/msg/String | Count: 20' in out, err


def test_mcap_ros2_writer_file_is_read_and_recovered(tmp_path):
    """The issue's example: mcap_ros2.writer, Schema/Channel in chunks; truncations."""
    path = tmp_path / 'w.mcap'
    with open(path, 'wb') as stream:
        writer = mcap_ros2.writer.Writer(stream, chunk_size=300)
        schema = writer.register_msgdef('std_msgs/msg/String', 'string data')
        for i in range(40):
            writer.write_message('/c', schema, {'data': f'x{i}'}, log_time=T0 + i,
                                 publish_time=T0 + i, sequence=i)
        writer.finish()
    code, out, err = run_main(['bag', 'info', path])
    assert code == 0 and 'Topic: /c | Type: std_msgs/msg/String | Count: 40' in out, err
    with BagReader(path) as reader:
        full = [cdr.decode(STRING, m[2])['data'] for m in reader.messages()]
    assert full == [f'x{i}' for i in range(40)]
    data = path.read_bytes()
    kept_before, lengths = 0, []
    for cut in range(len(data) // 4, len(data), 97):
        broken = tmp_path / 'cut.mcap'
        broken.write_bytes(data[:cut])
        with pytest.raises(BagError, match='truncated|unfinished'):
            BagReader(broken)
        out_dir = tmp_path / f'fixed_{cut}'
        try:
            counts = recover(broken, out_dir)
        except BagError as exc:
            assert 'nothing' in str(exc)
            continue
        with BagReader(out_dir) as reader:
            kept = [cdr.decode(STRING, m[2])['data'] for m in reader.messages()]
        assert kept == full[:len(kept)] and counts == {'/c': len(kept)}
        assert len(kept) >= kept_before  # a longer file never keeps less
        kept_before = len(kept)
        lengths.append(len(kept))
    assert min(lengths) < 40 and max(lengths) == 40, lengths


def _records(*records, pad=0):
    """Serialize records; ``pad`` zero bytes after each body (later fields of a newer spec)."""
    out = b''
    for record in records:
        builder = RecordBuilder()
        record.write(builder)
        raw = builder.end()
        opcode, length = struct.unpack_from('<BQ', raw)
        out += struct.pack('<BQ', opcode, length + pad) + raw[9:] + b'\x00' * pad
    return out


def _chunk(msgs, ids, extra=()):
    builder = RecordBuilder()
    for record in extra:
        record.write(builder)
    index = {}
    for seq, (topic, _, data, log_time) in enumerate(msgs):
        index.setdefault(ids[topic], []).append((log_time, builder.count))
        Message(ids[topic], log_time, data, log_time, seq).write(builder)
    raw = builder.end()
    import zlib
    chunk = Chunk(compression='', data=raw, message_start_time=msgs[0][3],
                  message_end_time=msgs[-1][3], uncompressed_crc=zlib.crc32(raw),
                  uncompressed_size=len(raw))
    return chunk, [MessageIndex(cid, entries) for cid, entries in index.items()]


@pytest.mark.parametrize('where', ['top level', 'top level, padded records',
                                   'only in summary', 'only in summary, no statistics'])
def test_schemas_and_channels_outside_chunks(tmp_path, where):
    """Hand-assembled from the library's record classes (its Writer cannot place them)."""
    msgs = sample_messages()
    ids = {'/cmd_vel': 1, '/chatter': 2}
    schemas = [Schema(1, schema_text(TWIST).encode(), 'ros2msg', TWIST),
               Schema(2, schema_text(STRING).encode(), 'ros2msg', STRING)]
    qos = {'offered_qos_profiles': '- reliability: reliable\n  durability: volatile\n'}
    channels = [Channel(1, '/cmd_vel', 'cdr', qos, 1), Channel(2, '/chatter', 'cdr', {}, 2)]
    chunk, indexes = _chunk(msgs, ids)
    pad = 5 if 'padded' in where else 0
    head = MAGIC + _records(Header('ros2', 'test'), pad=pad)
    top = _records(*schemas, *channels, pad=pad) if where.startswith('top level') else b''
    chunk_at = len(head) + len(top)
    chunk_bytes = _records(chunk)
    index_at = chunk_at + len(chunk_bytes)
    offsets, pos = {}, index_at
    for index in indexes:
        offsets[index.channel_id] = pos
        pos += len(_records(index))
    data = head + top + chunk_bytes + _records(*indexes)
    from mcap.records import Metadata
    data += _records(Metadata('site', {'robot': 'base1'}), DataEnd(0), pad=pad)
    summary_start = len(data)
    summary = [] if where.startswith('top level') else [*schemas, *channels]
    if where != 'only in summary, no statistics':
        summary.append(Statistics(
            message_count=len(msgs), schema_count=2, channel_count=2, attachment_count=0,
            metadata_count=1, chunk_count=1, message_start_time=msgs[0][3],
            message_end_time=msgs[-1][3],
            channel_message_counts=dict(collections.Counter(ids[m[0]] for m in msgs))))
    summary.append(ChunkIndex(
        message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
        chunk_start_offset=chunk_at, chunk_length=len(chunk_bytes),
        message_index_offsets=offsets, message_index_length=pos - index_at,
        compression='', compressed_size=len(chunk.data), uncompressed_size=len(chunk.data)))
    data += _records(*summary, pad=pad) + _records(Footer(summary_start, 0, 0)) + MAGIC
    path = tmp_path / 'hand.mcap'
    path.write_bytes(data)
    with BagReader(path) as reader:
        got = [(m[0], bytes(m[2]), m[3]) for m in reader.messages()]
        assert got == sorted([(t, d, lt) for t, _, d, lt in msgs], key=lambda m: m[2])
        assert np.array_equal(read_arrays(reader, ['/cmd_vel'])['/cmd_vel']['v'],
                              np.arange(60.0))
        assert ('site', {'robot': 'base1'}) in reader.metadata_records


def write_bag_dir(path, files, version, qos_as_string, name_type=TWIST):
    """A rosbag2 directory with ``metadata.yaml`` of ``version`` listing ``files``."""
    path.mkdir()
    profile = {'history': 1, 'depth': 10, 'reliability': 1, 'durability': 2} \
        if version < 9 else {'history': 'keep_last', 'depth': 10,
                             'reliability': 'reliable', 'durability': 'volatile'}
    topics = [{'topic_metadata': {
        'name': '/cmd_vel', 'type': name_type, 'serialization_format': 'cdr',
        'offered_qos_profiles': yaml.safe_dump([profile]) if qos_as_string else [profile]},
        'message_count': 0}]
    rel = []
    for i, msgs in enumerate(files):
        rel.append(f'{path.name}_{i}.mcap')
        write_library_file(path / rel[-1], msgs, attachments=False)
    meta = {'rosbag2_bagfile_information': {
        'version': version, 'storage_identifier': 'mcap', 'relative_file_paths': rel,
        'duration': {'nanoseconds': 0}, 'starting_time': {'nanoseconds_since_epoch': T0},
        'message_count': 0, 'topics_with_message_count': topics,
        'compression_format': '', 'compression_mode': ''}}
    (path / 'metadata.yaml').write_text(yaml.safe_dump(meta))


@pytest.mark.parametrize('version', [4, 5, 6, 7, 8, 9])
def test_split_bags_and_metadata_versions(tmp_path, version):
    msgs = sample_messages()
    bag = tmp_path / 'split'
    write_bag_dir(bag, [msgs[:30], msgs[30:]], version, qos_as_string=version % 2 == 0)
    with BagReader(bag) as reader:
        assert len(reader.files) == 2
        assert counts_of(reader) == {'/cmd_vel': 60, '/chatter': 20}
        got = [(m[0], bytes(m[2]), m[3]) for m in reader.messages()]
        assert got == [(t, d, lt) for t, _, d, lt in msgs]
        assert np.array_equal(read_arrays(reader, ['/cmd_vel'])['/cmd_vel']['v'],
                              np.arange(60.0))
    code, out, err = run_main(['bag', 'info', bag])
    assert code == 0 and 'split_0.mcap\n                   split_1.mcap' in out, err
    shutil.rmtree(bag)


def test_type_names_without_msg(tmp_path):
    msgs = [(t, ty.replace('/msg/', '/'), d, lt) for t, ty, d, lt in sample_messages()]
    path = tmp_path / 'short.mcap'
    write_library_file(path, msgs)
    with BagReader(path) as reader:
        assert reader.topics['/cmd_vel'].type == 'geometry_msgs/Twist'
        assert np.array_equal(read_arrays(reader, ['/cmd_vel'])['/cmd_vel']['v'],
                              np.arange(60.0))


def test_service_events_are_listed_and_not_decoded(tmp_path):
    msgs = sample_messages()
    event = ('/add/_service_event', 'example_interfaces/srv/AddTwoInts_Event',
             b'\x00\x01\x00\x00garbage', T0 + 5)
    path = tmp_path / 'srv.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='test')
        ids = {}
        for topic, type_name, _, _ in msgs + [event]:
            if topic not in ids:
                text = 'int64 a\n' if 'srv' in type_name else schema_text(type_name)
                schema = writer.register_schema(type_name, 'ros2msg', text.encode())
                ids[topic] = writer.register_channel(topic, 'cdr', schema)
        for topic, _, data, log_time in msgs + [event] * 3:
            writer.add_message(ids[topic], log_time, data, log_time)
        writer.finish()
    with BagReader(path) as reader:
        assert reader.topics['/add/_service_event'].service
        assert reader.topics['/add/_service_event'].count == 3
        arrays = read_arrays(reader)
    assert '/add/_service_event' not in arrays and len(arrays['/cmd_vel']['v']) == 60
    code, out, err = run_main(['bag', 'info', path])
    assert code == 0, err
    assert 'Service: /add | Type: example_interfaces/srv/AddTwoInts | Event Count: 3' in out
    assert 'Messages:          80' in out and 'Services:          1' in out


def test_zero_message_bags(tmp_path):
    path = tmp_path / 'none.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(TWIST, 'ros2msg', schema_text(TWIST).encode())
        writer.register_channel('/cmd_vel', 'cdr', schema)
        writer.finish()
    with BagReader(path) as reader:
        assert counts_of(reader) == {'/cmd_vel': 0} and reader.duration_ns == 0
        assert len(read_arrays(reader)['/cmd_vel']['t']) == 0
    code, out, err = run_main(['bag', 'info', path])
    assert code == 0 and 'Count: 0' in out and 'Messages:          0' in out, err


def test_files_that_are_not_mcap_exit_2_with_one_line(tmp_path):
    (tmp_path / 'notes.mcap').write_text('hello\n' * 100)
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'x.mcap').write_bytes(struct.pack('<Q', 7) * 40)
    for path in (tmp_path / 'notes.mcap', tmp_path / 'bag'):
        for argv in (['bag', 'info', path], ['analyze', path], ['bag', 'recover', path,
                                                                tmp_path / 'out']):
            code, out, err = run_main(argv)
            assert code == 2 and err.startswith('fsmc: error: ') and err.count('\n') == 1
            assert 'not an MCAP file' in err, err


def test_sim_bag_passes_the_mcap_library_with_crc_validation(tmp_path, monkeypatch):
    """`fsmc sim --out`: CRCs everywhere, ids from 1, a sequence per channel, type hashes."""
    monkeypatch.setenv('ROS_DISTRO', 'jazzy')
    code, _, err = run_main(['sim', '--duration', '0.5', '--dt', '0.01', '--out',
                             tmp_path / 'sim'])
    assert code == 0, err
    path = tmp_path / 'sim' / 'sim_0.mcap'
    records = list(StreamReader(open(path, 'rb'), validate_crcs=True).records)
    data_end = next(r for r in records if isinstance(r, DataEnd))
    footer = next(r for r in records if isinstance(r, Footer))
    assert data_end.data_section_crc != 0 and footer.summary_crc != 0
    from fsmc_ros.bag import mcap_io
    raw = path.read_bytes()
    assert mcap_io.summary_crc_ok(raw, len(raw) - 8 - mcap_io.FOOTER_SIZE, footer)
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 0
        assert all(c.message_index_offsets for c in summary.chunk_indexes)
        assert sorted(summary.channels) == list(range(1, len(summary.channels) + 1))
        sequences = collections.defaultdict(list)
        for _, channel, message in reader.iter_messages():
            sequences[channel.id].append(message.sequence)
        for channel in summary.channels.values():
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_'), channel.topic
            assert sequences[channel.id] == list(range(1, len(sequences[channel.id]) + 1))
        names = [m.name for m in reader.iter_metadata()]
        rosbag2 = next(m for m in reader.iter_metadata() if m.name == 'rosbag2')
    assert names == ['fsmc_ros', 'rosbag2']
    assert yaml.safe_load(rosbag2.metadata['serialized_metadata'])['ros_distro'] == 'jazzy'
    code, out, err = run_main(['bag', 'info', tmp_path / 'sim'])
    assert code == 0, err
    for line in ('Files:             sim_0.mcap', 'Bag size:          ',
                 'Storage id:        mcap', 'ROS Distro:        jazzy',
                 'Duration:          0.500000000s', 'Messages:          459',
                 'Topic information: Topic: /clock | Type: rosgraph_msgs/msg/Clock | '
                 'Count: 51 | Serialization Format: cdr', 'Services:          0'):
        assert line in out, line


def test_tolerant_read_survives_the_loss_of_the_chunk_with_the_channels(tmp_path):
    """The mcap writers put Channel records in the first chunk that follows them."""
    path = tmp_path / 'w.mcap'
    with open(path, 'wb') as stream:
        writer = mcap_ros2.writer.Writer(stream, chunk_size=200)
        string = writer.register_msgdef('std_msgs/msg/String', 'string data')
        for i in range(30):
            writer.write_message('/a', string, {'data': f'a{i}'}, log_time=T0 + 2 * i)
            if i >= 10:
                if i == 10:
                    number = writer.register_msgdef('std_msgs/msg/Int32', 'int32 data')
                writer.write_message('/b', number, {'data': i}, log_time=T0 + 2 * i + 1)
        writer.finish()
    data = bytearray(path.read_bytes())
    from fsmc_ros.bag import mcap_io
    records = list(mcap_io.iter_records(data, 8, False))
    off, body = next((o, b) for op, o, b in records if op == mcap_io.Opcode.CHUNK)
    data[off + 9 + len(body) - 3] ^= 0xFF  # the first chunk's payload: CRC or zstd fails
    end = next(o for op, o, _ in records if op == mcap_io.Opcode.DATA_END)
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(bytes(data[:end]))  # killed before the summary: no repeated channels
    with BagReader(broken, tolerant=True) as reader:
        # the /a messages of the later chunks (those of the lost chunk are not counted)
        assert reader.skipped_chunks == 1 and 20 < reader.orphan_messages < 30
        kept = [cdr.decode('std_msgs/msg/Int32', m[2])['data'] for m in reader.messages()]
        assert list(reader.topics) == ['/b']
    assert kept == list(range(10, 30))  # /b's Schema and Channel came in a later chunk
    counts = recover(broken, tmp_path / 'fixed')
    assert counts == {'/b': 20}
    with pytest.raises(BagError):
        BagReader(broken)
