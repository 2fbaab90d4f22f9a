"""
Hostile files: fuzzed bags and adversarial YAML end in a one-line error or a correct result.

Every case runs in-process under a time bound and a tracemalloc peak-memory bound, and only
the package's own error type may come out (BagError for bags, ConfigError for parameter
files); the CLI cases must exit 0 or 2 with one ``fsmc: error:`` line on stderr. A few
cases also run the real ``fsmc`` console script in a subprocess with a timeout, to show
that no traceback reaches the user.
"""

import contextlib
import io
import json
from pathlib import Path
import shutil
import struct
import subprocess
import sys
import time
import tracemalloc

from hypothesis import HealthCheck, given, settings, strategies as st
import numpy as np
import pytest
import yaml

from conftest import TWIST_T0, write_twist_bag
from fsmc_ros import cli
from fsmc_ros.analysis.run import load_run
from fsmc_ros.bag import BagError, BagReader, BagWriter, cdr
from fsmc_ros.bag import mcap_io as mio
from fsmc_ros.bag.mcap_io import Opcode
from mcap.writer import CompressionType, IndexType, Writer as McapWriter
from fsmc_ros.core.config import ConfigError, load_config, values_from_yaml_text

FSMC = str(Path(sys.executable).with_name('fsmc'))
T0 = TWIST_T0  # [ns]
TIME_LIMIT = 5.0  # per case, generous for a slow CI machine [s]
MEMORY_LIMIT = 64 << 20  # tracemalloc peak per case, for inputs under 100 kB [bytes]
FUZZ = settings(max_examples=20, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
HUGE_LENGTHS = [1 << 60, (1 << 64) - 1, 1 << 32, (1 << 31) + 7, 0]


# -- bounded execution --------------------------------------------------------------------

@contextlib.contextmanager
def bounded(what, limit=TIME_LIMIT, memory=MEMORY_LIMIT):
    """Fail when the body takes longer than ``limit`` s or allocates over ``memory``."""
    tracemalloc.start()
    start = time.perf_counter()
    try:
        yield
    finally:
        elapsed = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert elapsed < limit, f'{what}: took {elapsed:.1f} s'
    assert peak < memory, f'{what}: peak allocation {peak / 1e6:.1f} MB'


def one_line(exc):
    text = str(exc)
    assert text and '\n' not in text, repr(text)
    return text


def run_main(argv):
    """Run ``fsmc`` in-process; return (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def assert_cli_outcome(code, err):
    assert code in (0, 2), (code, err)
    assert 'Traceback' not in err
    if code == 2:
        assert err.startswith('fsmc: error: ') and err.count('\n') == 1, err


# -- sample bags --------------------------------------------------------------------------

def record(opcode, body):
    """Return one framed MCAP record: opcode u8, length u64, body."""
    return struct.pack('<BQ', opcode, len(body)) + body


def write_uncompressed(src, dst, per_chunk=20):
    """
    Rewrite a bag as one MCAP file with uncompressed, CRC-less chunks and no summary.

    Without compression and CRC a flipped bit reaches the message records and the message
    indexes themselves, which the zstd frames and CRCs of the normal writer would catch.
    The mcap library writes it, with the Schema and Channel records inside the chunks.
    """
    with BagReader(src) as reader:
        topics = list(reader.topics.values())
        msgs = list(reader.messages())
    with open(dst, 'wb') as stream:
        writer = McapWriter(stream, compression=CompressionType.NONE, enable_crcs=False,
                            index_types=IndexType.MESSAGE, repeat_channels=False,
                            repeat_schemas=False, use_statistics=False,
                            use_summary_offsets=False, chunk_size=1 << 30)
        writer.start(profile='ros2', library='test')
        ids = {}
        for info in topics:
            schema = writer.register_schema(info.type, 'ros2msg', info.definition.encode())
            ids[info.name] = writer.register_channel(info.name, 'cdr', schema, {
                'offered_qos_profiles': yaml.safe_dump(info.qos)})
        for i, (topic, _, data, log_time, pub) in enumerate(msgs):
            writer.add_message(ids[topic], log_time, data, pub, i)
            if (i + 1) % per_chunk == 0:
                writer.flush()
        writer.finish()
    return [(m[0], m[2], m[3]) for m in msgs]


def payload_ranges(data):
    """(start, end) byte ranges of the compressed payloads of the chunks of an MCAP file."""
    ranges = []
    for opcode, offset, body in mio.iter_records(data, 8, tolerant=False):
        if opcode == Opcode.CHUNK:
            (name_len,) = struct.unpack_from('<I', body, 28)
            head = 9 + 28 + 4 + name_len + 8
            ranges.append((offset + head, offset + 9 + len(body)))
    return ranges


@pytest.fixture(scope='module')
def samples(tmp_path_factory):
    """Sample bags: a multi-chunk Twist bag, a `fsmc sim --out` bag, an uncompressed one."""
    root = tmp_path_factory.mktemp('samples')
    twist = write_twist_bag(root / 'twist')
    code, _, err = run_main(['sim', '--duration', '0.2', '--dt', '0.01', '--out',
                             root / 'sim'])
    assert code == 0, err
    with BagReader(root / 'sim') as reader:
        sim = [(m[0], m[2], m[3]) for m in reader.messages()]
    raw = write_uncompressed(root / 'sim', root / 'raw.mcap')
    assert raw == sim
    metrics = run_main(['analyze', root / 'sim', '--json'])[1]
    return {
        'root': root,
        'twist': (root / 'twist' / 'twist_0.mcap').read_bytes(), 'twist_msgs': twist,
        'sim_dir': root / 'sim', 'sim': (root / 'sim' / 'sim_0.mcap').read_bytes(),
        'sim_msgs': sim, 'raw': (root / 'raw.mcap').read_bytes(),
        'metrics': json.loads(metrics),
    }


def read_all(path, tolerant):
    """Open a bag and read every message; check the reader agrees with itself."""
    with BagReader(path, tolerant=tolerant) as reader:
        msgs = [(m[0], bytes(m[2]), m[3]) for m in reader.messages()]
        counts = {name: info.count for name, info in reader.topics.items()}
        assert len(msgs) == reader.message_count, 'messages() disagrees with the counts'
        for name, count in counts.items():
            assert sum(1 for m in msgs if m[0] == name) == count, name
        assert [m[2] for m in msgs] == sorted(m[2] for m in msgs)
    return msgs


def outcome(path, tolerant):
    """Return the messages of a bag or the BagError; any other exception fails the test."""
    with bounded(f'BagReader(tolerant={tolerant})'):
        try:
            return read_all(path, tolerant)
        except BagError as exc:
            one_line(exc)
            return exc


def flip(data, flips):
    buf = bytearray(data)
    for pos, bit in flips:
        buf[pos % len(buf)] ^= 1 << bit
    return bytes(buf)


# -- the bag reader -----------------------------------------------------------------------

@FUZZ
@given(cut=st.integers(0, 100_000))
def test_truncated_bag_strict_refuses_tolerant_keeps_a_prefix(samples, tmp_path, cut):
    for key in ('twist', 'sim', 'raw'):
        data = samples[key]
        cut_at = cut % len(data)
        path = tmp_path / f'{key}.mcap'
        path.write_bytes(data[:cut_at])
        strict = outcome(path, tolerant=False)
        assert isinstance(strict, BagError), f'{key}: strict read a file cut at {cut_at}'
        tolerant = outcome(path, tolerant=True)
        original = samples[f'{key}_msgs'] if key != 'raw' else samples['sim_msgs']
        if not isinstance(tolerant, BagError):
            # complete chunks only, so what is kept is exactly the start of the original
            assert tolerant == original[:len(tolerant)], f'{key}: cut at {cut_at}'


@FUZZ
@given(flips=st.lists(st.tuples(st.integers(0, 1 << 20), st.integers(0, 7)),
                      min_size=1, max_size=6))
def test_bit_flipped_bag_gives_error_or_consistent_read(samples, tmp_path, flips):
    for key in ('twist', 'sim', 'raw'):
        data = samples[key]
        broken = flip(data, flips)
        path = tmp_path / f'{key}.mcap'
        path.write_bytes(broken)
        for tolerant in (False, True):
            outcome(path, tolerant)  # read_all checks the counts against the messages


@FUZZ
@given(flips=st.lists(st.tuples(st.integers(0, 1 << 20), st.integers(0, 7)),
                      min_size=1, max_size=4))
def test_flip_inside_a_chunk_payload_is_detected(samples, tmp_path, flips):
    """Zstd frames and the chunk CRC protect the payload: error, or the original data."""
    data = samples['sim']
    ranges = payload_ranges(data)
    size = sum(end - start for start, end in ranges)
    moved = []
    for pos, bit in flips:
        pos %= size
        for start, end in ranges:
            if pos < end - start:
                moved.append((start + pos, bit))
                break
            pos -= end - start
    path = tmp_path / 'sim.mcap'
    path.write_bytes(flip(data, moved))
    result = outcome(path, tolerant=False)
    assert isinstance(result, BagError) or result == samples['sim_msgs']


@FUZZ
@given(pos=st.integers(0, 1 << 20), value=st.sampled_from(HUGE_LENGTHS),
       width=st.sampled_from([4, 8]))
def test_huge_length_fields_do_not_allocate(samples, tmp_path, pos, value, width):
    """A length field claiming 2^60 bytes must end in an error, not in an allocation."""
    for key in ('sim', 'raw'):
        buf = bytearray(samples[key])
        pos_at = pos % (len(buf) - width)
        buf[pos_at:pos_at + width] = (value % (1 << (8 * width))).to_bytes(width, 'little')
        path = tmp_path / f'{key}.mcap'
        path.write_bytes(bytes(buf))
        for tolerant in (False, True):
            outcome(path, tolerant)


@FUZZ
@given(body=st.binary(max_size=4096), head=st.booleans(), tail=st.booleans())
def test_random_bytes_are_refused(tmp_path, body, head, tail):
    data = (mio.MAGIC if head else b'') + body + (mio.MAGIC if tail else b'')
    path = tmp_path / 'random.mcap'
    path.write_bytes(data)
    for tolerant in (False, True):
        result = outcome(path, tolerant)
        assert isinstance(result, BagError)  # no header and no message survives noise


RECORDS = st.tuples(
    st.sampled_from([Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.CHUNK,
                     Opcode.MESSAGE_INDEX, Opcode.METADATA, Opcode.DATA_END, 0x00, 0x7F]),
    st.binary(max_size=200),
    st.one_of(st.none(), st.sampled_from(HUGE_LENGTHS)))


@FUZZ
@given(records=st.lists(RECORDS, max_size=12))
def test_record_soup_after_a_valid_header(samples, tmp_path, records):
    """Well-framed records with random bodies (and lying lengths) after the sim schemas."""
    data = samples['raw']
    first_chunk = next(off for op, off, _ in mio.iter_records(data, 8, False)
                       if op == Opcode.CHUNK)
    buf = bytearray(data[:first_chunk])
    for opcode, body, length in records:
        buf += struct.pack('<BQ', opcode, len(body) if length is None else length) + body
    buf += mio.MAGIC
    path = tmp_path / 'soup.mcap'
    path.write_bytes(bytes(buf))
    for tolerant in (False, True):
        outcome(path, tolerant)


def test_decompression_bomb_is_refused_without_allocating(tmp_path):
    """A chunk whose zstd or lz4 frame inflates far beyond the size the chunk claims."""
    import lz4.frame
    import zstandard
    inflated = b'\x00' * (200 << 20)
    for compression, payload in (('zstd', zstandard.ZstdCompressor().compress(inflated)),
                                 ('lz4', lz4.frame.compress(inflated))):
        buf = bytearray(mio.MAGIC + record(Opcode.HEADER, struct.pack('<I', 4) + b'ros2'
                                           + struct.pack('<I', 0)))
        name = compression.encode()
        buf += record(Opcode.CHUNK, struct.pack('<QQQI', T0, T0, 1000, 0)
                      + struct.pack('<I', len(name)) + name
                      + struct.pack('<Q', len(payload)) + payload)
        buf += record(Opcode.DATA_END, struct.pack('<I', 0)) + mio.MAGIC
        path = tmp_path / f'{compression}.mcap'
        path.write_bytes(bytes(buf))
        for tolerant in (False, True):
            with bounded(f'{compression} bomb', memory=16 << 20):
                with pytest.raises(BagError) as info:
                    read_all(path, tolerant)
            one_line(info.value)


# -- the CLI: bag info, bag recover, analyze ----------------------------------------------

MUTATIONS = st.one_of(
    st.tuples(st.just('cut'), st.integers(0, 1 << 20)),
    st.tuples(st.just('flip'), st.lists(st.tuples(st.integers(0, 1 << 20),
                                                  st.integers(0, 7)), min_size=1,
                                        max_size=4)))


def mutate(data, mutation):
    kind, arg = mutation
    return data[:arg % len(data)] if kind == 'cut' else flip(data, arg)


@settings(FUZZ, max_examples=12)
@given(mutation=MUTATIONS, source=st.sampled_from(['sim', 'raw']))
def test_cli_on_mutated_bags(samples, tmp_path, mutation, source):
    bag = tmp_path / 'bag'
    shutil.rmtree(bag, ignore_errors=True)
    bag.mkdir()
    (bag / 'bag_0.mcap').write_bytes(mutate(samples[source], mutation))
    fixed = tmp_path / 'fixed'
    shutil.rmtree(fixed, ignore_errors=True)
    for argv in (['bag', 'info', bag], ['bag', 'info', '--tolerant', bag],
                 ['bag', 'recover', bag, fixed], ['analyze', '--json', bag],
                 ['analyze', '--json', '--tolerant', bag]):
        with bounded(' '.join(map(str, argv[:2]))):
            code, out, err = run_main(argv)
        assert_cli_outcome(code, err)
        if argv[1] == 'recover' and code == 0:
            kept = read_all(fixed, tolerant=False)  # a finished bag, strict mode opens it
            assert f'recovered {len(kept)} messages' in out
            if mutation[0] == 'cut':
                assert kept == samples['sim_msgs'][:len(kept)]
        if argv[0] == 'analyze' and code == 0:
            json.loads(out)


@settings(FUZZ, max_examples=25)
@given(odom=st.binary(max_size=400), ref=st.binary(max_size=400), n=st.integers(0, 4))
def test_analyze_with_garbage_cdr(tmp_path, odom, ref, n):
    """Valid MCAP, nonsense message bytes: load_run raises BagError or returns series."""
    bag = tmp_path / 'garbage'
    shutil.rmtree(bag, ignore_errors=True)
    with BagWriter(bag) as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        writer.add_topic('/reference', 'nav_msgs/msg/Odometry')
        for i in range(n):
            writer.write('/odom', b'\x00\x01\x00\x00' + odom, T0 + i)
            writer.write('/reference', b'\x00\x01\x00\x00' + ref, T0 + i)
    with bounded('load_run'):
        try:
            run = load_run(bag)
        except BagError as exc:
            one_line(exc)
            return
    assert len(run.series['t']) == n


def test_analyze_of_intact_sim_bag_equals_sim(samples):
    metrics = samples['metrics']
    assert metrics['samples'] == 21 and metrics['mean_abs_xe'] > 0


def test_bags_that_are_not_bags(samples, tmp_path):
    """Each case: the words of its one-line error, from the reader and from the CLI."""
    cases = []
    (tmp_path / 'nometa').mkdir()
    cases.append((tmp_path / 'nometa', 'no metadata.yaml'))
    noanalysis = tmp_path / 'noanalysis'
    with BagWriter(noanalysis) as writer:
        writer.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        writer.write('/cmd_vel', cdr.encode('geometry_msgs/msg/Twist', {}), T0)
    with open(tmp_path / 'profile.mcap', 'wb') as stream:
        writer = McapWriter(stream)
        writer.start(profile='ros1', library='test')
        writer.register_channel('/odom', 'cdr', 0)
        writer.finish()
    cases.append((tmp_path / 'profile.mcap', 'wrong MCAP profile'))
    with open(tmp_path / 'noschema.mcap', 'wb') as stream:
        writer = McapWriter(stream)
        writer.start(profile='ros2', library='test')
        channel = writer.register_channel('/odom', 'cdr', 7)
        writer.add_message(channel, T0, b'\x00\x01\x00\x00', T0, 1)
        writer.finish()
    cases.append((tmp_path / 'noschema.mcap', 'missing schema 7'))
    shutil.copytree(samples['sim_dir'], tmp_path / 'hostile_meta')
    side_effect = tmp_path / 'pwned'
    (tmp_path / 'hostile_meta' / 'metadata.yaml').write_text(
        f'!!python/object/apply:os.system ["touch {side_effect}"]\n')
    cases.append((tmp_path / 'hostile_meta', 'not a rosbag2 metadata file'))
    shutil.copytree(samples['sim_dir'], tmp_path / 'nested_meta')
    (tmp_path / 'nested_meta' / 'metadata.yaml').write_text('a: ' + '[' * 50_000)
    cases.append((tmp_path / 'nested_meta', 'not a rosbag2 metadata file'))
    shutil.copytree(samples['sim_dir'], tmp_path / 'escape')
    (tmp_path / 'escape' / 'metadata.yaml').write_text(yaml.safe_dump(
        {'rosbag2_bagfile_information': {'storage_identifier': 'mcap',
                                         'relative_file_paths': ['/dev/zero']}}))
    cases.append((tmp_path / 'escape', 'missing'))
    for path, words in cases:
        with bounded(str(path)):
            with pytest.raises(BagError, match=words) as info:
                read_all(path, tolerant=False)
        one_line(info.value)
        code, _, err = run_main(['bag', 'info', path])
        assert code == 2 and words in err, err
        assert_cli_outcome(code, err)
    assert not side_effect.exists()
    with pytest.raises(BagError, match='no /odom or /reference topic'):
        load_run(noanalysis)
    code, _, err = run_main(['analyze', noanalysis])
    assert code == 2 and 'analysis needs /odom, /reference' in err
    assert_cli_outcome(code, err)


def test_console_script_prints_no_traceback(samples, tmp_path):
    """The real `fsmc` executable on broken input: exit 2, one stderr line, in time."""
    bag = tmp_path / 'cut'
    bag.mkdir()
    (bag / 'cut_0.mcap').write_bytes(samples['sim'][:len(samples['sim']) // 2])
    (tmp_path / 'noise.mcap').write_bytes(np.random.default_rng(3).bytes(3000))
    for argv in (['bag', 'info', bag], ['analyze', bag], ['analyze', tmp_path / 'noise.mcap'],
                 ['bag', 'recover', tmp_path / 'noise.mcap', tmp_path / 'out']):
        proc = subprocess.run([FSMC, *map(str, argv)], capture_output=True, text=True,
                              timeout=60)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.startswith('fsmc: error: ') and proc.stderr.count('\n') == 1
    proc = subprocess.run([FSMC, 'bag', 'recover', str(bag), str(tmp_path / 'fixed')],
                          capture_output=True, text=True, timeout=60)
    assert (proc.returncode == 2 and proc.stderr.count('\n') == 1) or (
        proc.returncode == 0 and 'recovered' in proc.stdout), proc.stderr


# -- YAML: the config loader and fsmc sim --config ----------------------------------------

def laughs(levels=9, width=10, leaf='1.0'):
    """Return billion-laughs YAML: ``width ** levels`` leaves through nested aliases."""
    lines = [f'l0: &l0 [{", ".join([leaf] * width)}]']
    for i in range(1, levels):
        lines.append(f'l{i}: &l{i} [{", ".join([f"*l{i - 1}"] * width)}]')
    return '\n'.join(lines) + '\n'


def map_laughs(levels=9, width=10):
    """Make the same bomb with mappings, which a loader that flattens sections walks."""
    lines = ['m0: &m0 {' + ', '.join(f'k{j}: 1.0' for j in range(width)) + '}']
    for i in range(1, levels):
        lines.append(f'm{i}: &m{i} {{' + ', '.join(f'k{j}: *m{i - 1}'
                                                   for j in range(width)) + '}')
    return '\n'.join(lines) + f'\nkinematic: *m{levels - 1}\n'


def list_laughs(levels=7, width=10):
    """Put an alias bomb inside the value of a real list parameter."""
    anchors = [f'&a0 [{", ".join(["1.0"] * width)}]']
    for i in range(1, levels):
        anchors.append(f'&a{i} [{", ".join([f"*a{i - 1}"] * width)}]')
    return f'scenario: {{initial_error: [{", ".join(anchors)}]}}\n'


HOSTILE_YAML = [
    ('malformed', 'kinematic: {k: [1, 2\nrobot: }', 'malformed YAML at line'),
    ('tab', 'kinematic:\n\tk: 1\n', 'malformed YAML'),
    ('not a mapping', '[1, 2, 3]\n', 'expected a mapping'),
    ('scalar', '42\n', 'expected a mapping'),
    ('key not a string', '{1: 2}\n', 'parameter names must be strings'),
    ('unknown', 'kinematic: {kk: 1.0}\n', 'unknown parameter: kinematic.kk'),
    ('code tag', 'kinematic: {k: !!python/object/apply:os.system ["touch {PWNED}"]}\n',
     'could not determine a constructor'),
    ('code tag top', '!!python/object/new:os.system ["touch {PWNED}"]\n',
     'could not determine a constructor'),
    ('billion laughs', laughs(), 'l1: a list of lists'),
    ('map laughs', map_laughs(), 'more than 10000 parameters'),
    ('list laughs', list_laughs(), 'scenario.initial_error'),
    ('1e400', 'kinematic: {k: 1.0e+400}\n', 'kinematic.k = inf'),
    ('-1e400', 'kinematic: {alpha: -1.0e+400}\n', 'kinematic.alpha'),
    ('nan', 'kinematic: {k: .nan}\n', 'kinematic.k'),
    ('huge int', 'kinematic: {k: ' + '9' * 5000 + '}\n', 'digits'),
    ('list for number', 'kinematic: {k: [30, 31]}\n', 'kinematic.k'),
    ('dict for number', 'kinematic: {k: {value: 30}}\n', 'kinematic.k'),
    ('bool for number', 'kinematic: {k: true}\n', 'kinematic.k'),
    ('string for number', 'kinematic: {k: "30"}\n', 'kinematic.k'),
    ('null for number', 'kinematic: {k: null}\n', 'kinematic.k'),
    ('date for number', 'kinematic: {k: 2001-12-14}\n', 'kinematic.k'),
    ('binary for number', 'kinematic: {k: !!binary aGVsbG8=}\n', 'kinematic.k'),
    ('number for string', 'scenario: {trajectory: 3}\n', 'scenario.trajectory'),
    ('list for string', 'kinematic: {law: [paper]}\n', 'kinematic.law'),
    ('string for list', 'scenario: {initial_error: abc}\n', 'scenario.initial_error'),
    ('nested list', 'scenario: {initial_error: [[1], [2], [3]]}\n', 'scenario.initial_error'),
    ('deep flow', 'kinematic: {k: ' + '[' * 100_000 + ']' * 100_000 + '}\n', 'nest'),
    ('deep block', 'a:\n' + ''.join(' ' * i + f'k{i}:\n' for i in range(1, 400)), ''),
    ('ros wrapper broken', '/**: {ros__parameters: 3}\n', 'ros__parameters'),
]
ALLOWS_INF = ('limits.v_max', 'limits: {v_max: 1.0e+400}\n')


@pytest.mark.parametrize('name,text,words', HOSTILE_YAML, ids=[c[0] for c in HOSTILE_YAML])
def test_hostile_yaml_is_a_one_line_error(tmp_path, name, text, words):
    pwned = tmp_path / 'pwned'
    text = text.replace('{PWNED}', str(pwned))
    path = tmp_path / 'hostile.yaml'
    path.write_text(text)
    with bounded(name, memory=128 << 20):
        with pytest.raises(ConfigError) as info:
            load_config(path)
    message = one_line(info.value)
    assert words in message and len(message) < 500, message
    assert not pwned.exists(), 'a YAML tag executed code'


def test_inf_is_accepted_where_the_parameter_allows_it(tmp_path):
    key, text = ALLOWS_INF
    path = tmp_path / 'inf.yaml'
    path.write_text(text)
    assert load_config(path).limits.v_max == float('inf')


def test_huge_and_binary_files_are_refused_quickly(tmp_path):
    big = tmp_path / 'big.yaml'
    big.write_text('kinematic:\n' + ''.join(f'  k{i}: {i}\n' for i in range(300_000)))
    latin = tmp_path / 'latin1.yaml'
    latin.write_bytes('kinematic: {law: "pap\u00e9r"}\n'.encode('latin-1'))
    noise = tmp_path / 'noise.yaml'
    noise.write_bytes(np.random.default_rng(5).bytes(20_000))
    nul = tmp_path / 'nul.yaml'
    nul.write_bytes(b'kinematic: {k: 30\x00}\n')
    for path, words in ((big, 'larger than'), (latin, 'UTF-8'), (noise, ''), (nul, '')):
        with bounded(path.name):
            with pytest.raises(ConfigError) as info:
                load_config(path)
        assert words in one_line(info.value), info.value
    with pytest.raises(ConfigError, match='not found'):
        load_config(tmp_path / 'absent.yaml')


@FUZZ
@given(text=st.text(alphabet=st.sampled_from(list('kinematc:{}[],&*!-. \n\t0123456789"\'#|>'
                                                  'e%@`')),
                    max_size=300))
def test_fuzzed_yaml_text_raises_only_config_error(text):
    with bounded('values_from_yaml_text'):
        try:
            values_from_yaml_text(text, 'fuzz')
        except ConfigError as exc:
            one_line(exc)


def test_sim_config_cli_one_line_errors(tmp_path):
    """`fsmc sim --config` on hostile files, in-process and once through the console script."""
    pwned = tmp_path / 'pwned'
    files = {
        'code.yaml': f'kinematic: {{k: !!python/object/apply:os.system ["touch {pwned}"]}}\n',
        'laughs.yaml': map_laughs(),
        'inf.yaml': 'kinematic: {k: 1.0e+400}\n',
        'type.yaml': 'scenario: {dt: [1, 2]}\n',
        'deep.yaml': 'a: ' + '[' * 100_000 + '\n',
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
        with bounded(name, memory=128 << 20):
            code, _, err = run_main(['sim', '--config', tmp_path / name, '--duration', '0.1'])
        assert code == 2 and err.startswith('fsmc: error: ') and err.count('\n') == 1, err
        assert len(err) < 500
    proc = subprocess.run([FSMC, 'sim', '--config', str(tmp_path / 'code.yaml')],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.count('\n') == 1, proc.stderr
    assert not pwned.exists()


def test_summary_offsets_past_the_data_section_are_one_line_errors(samples, tmp_path):
    """Chunk and message index offsets that point outside the data section."""
    from mcap.data_stream import RecordBuilder
    from mcap.records import ChunkIndex
    data = samples['sim']
    footer_at = len(data) - 8 - mio.FOOTER_SIZE
    summary_start = struct.unpack_from('<Q', data, footer_at + 9)[0]
    for opcode, offset, body in mio.iter_records(data, summary_start, tolerant=False):
        if opcode == Opcode.CHUNK_INDEX:
            index = mio.parse(opcode, body)
            break
    for change in ({'message_index_offsets': {1: summary_start + 3}},
                   {'message_index_offsets': {1: len(data) + 100}},
                   {'chunk_start_offset': 1 << 62}):
        fields = dict(index.__dict__, **change)
        builder = RecordBuilder()
        ChunkIndex(**fields).write(builder)
        record = builder.end()
        if len(record) != 9 + len(body):
            continue  # another number of offsets: the summary would shift
        broken = bytearray(data)
        broken[offset:offset + len(record)] = record
        struct.pack_into('<I', broken, footer_at + 9 + 16, 0)  # no summary CRC to match
        path = tmp_path / 'offsets.mcap'
        path.write_bytes(bytes(broken))
        for tolerant in (False, True):
            result = outcome(path, tolerant)
            if isinstance(result, BagError):
                assert 'message index' in str(result) or 'chunk' in str(result), result
            else:
                assert result == samples['sim_msgs']
