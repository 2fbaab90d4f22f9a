"""Tolerant reading of killed recordings, `bag recover`, and bad input -> one-line BagError."""

import argparse
import os
import shutil

import numpy as np
import pytest

from conftest import TWIST_PER_CHUNK as PER_CHUNK, TWIST_T0 as T0, write_twist_bag
from fsmc_ros.bag import BagError, BagReader, BagWriter, recover
from fsmc_ros.commands.bag import add_bag_parser, add_replay_parser
from fsmc_ros.bag.mcap_io import MAGIC
from mcap.writer import Writer as McapWriter


def write_bag(path, n=200):
    """Write the shared Twist bag; return its messages' CDR bytes."""
    return [data for _, data, _ in write_twist_bag(path, n)]


def chunk_ends(mcap_file):
    from mcap.reader import make_reader
    with open(mcap_file, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    return sorted(c.chunk_start_offset + c.chunk_length for c in summary.chunk_indexes)


def test_tolerant_reader_keeps_every_complete_chunk(tmp_path):
    msgs = write_bag(tmp_path / 'full')
    mcap_file = tmp_path / 'full' / 'full_0.mcap'
    data = mcap_file.read_bytes()
    ends = chunk_ends(mcap_file)
    assert len(ends) == len(msgs) // PER_CHUNK
    with BagReader(mcap_file) as reader:
        assert reader.chunk_count == len(ends)
    rng = np.random.default_rng(0)
    cuts = sorted(set(rng.integers(ends[0] - 50, len(data) - 1, 60).tolist()) | set(ends)
                  | {e - 1 for e in ends})
    broken = tmp_path / 'broken.mcap'
    for cut in cuts:
        broken.write_bytes(data[:cut])
        expected = PER_CHUNK * sum(1 for e in ends if e <= cut)
        if expected == 0:
            with pytest.raises(BagError):
                BagReader(broken, tolerant=True)
            continue
        with BagReader(broken, tolerant=True) as reader:
            got = [bytes(m[2]) for m in reader.messages()]
            chunks = reader.chunk_count
        assert got == msgs[:expected], f'cut at {cut}'
        assert chunks == expected // PER_CHUNK, f'cut at {cut}'
        with pytest.raises(BagError, match='truncated|unfinished'):
            BagReader(broken)


def test_recover_makes_a_finished_bag(tmp_path):
    msgs = write_bag(tmp_path / 'full')
    data = (tmp_path / 'full' / 'full_0.mcap').read_bytes()
    cut = chunk_ends(tmp_path / 'full' / 'full_0.mcap')[5] + 7
    broken = tmp_path / 'killed'
    broken.mkdir()
    (broken / 'killed_0.mcap').write_bytes(data[:cut])  # no metadata.yaml, like SIGKILL
    counts = recover(broken, tmp_path / 'fixed')
    assert counts == {'/cmd_vel': 6 * PER_CHUNK}
    with BagReader(tmp_path / 'fixed') as reader:
        assert [bytes(m[2]) for m in reader.messages()] == msgs[:6 * PER_CHUNK]


def run_cli(argv, capsys):
    parser = argparse.ArgumentParser(prog='fsmc')
    sub = parser.add_subparsers(dest='command', required=True)
    add_bag_parser(sub)
    add_replay_parser(sub)
    args = parser.parse_args(argv)
    code = args.func(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_info_and_recover(tmp_path, capsys):
    write_bag(tmp_path / 'full')
    code, out, err = run_cli(['bag', 'info', str(tmp_path / 'full')], capsys)
    assert code == 0 and err == ''
    assert '/cmd_vel' in out and 'Count: 200' in out and 'Duration:          1.990000000s' in out
    data = (tmp_path / 'full' / 'full_0.mcap').read_bytes()
    (tmp_path / 'k.mcap').write_bytes(data[:len(data) // 2])
    code, out, err = run_cli(['bag', 'recover', str(tmp_path / 'k.mcap'),
                              str(tmp_path / 'out')], capsys)
    assert code == 0 and 'recovered' in out and '/cmd_vel:' in out
    args = argparse.ArgumentParser()
    sub = args.add_subparsers()
    add_replay_parser(sub)
    ns = args.parse_args(['replay', 'b', '--rate', '2', '--topics', '/a', '/b', '--clock'])
    assert (ns.rate, ns.topics, ns.clock, ns.loop) == (2.0, ['/a', '/b'], True, False)


def bad_inputs(tmp_path):
    """Yield (path, words expected in the message)."""
    write_bag(tmp_path / 'good', n=50)
    good = (tmp_path / 'good' / 'good_0.mcap').read_bytes()
    (tmp_path / 'truncated.mcap').write_bytes(good[:len(good) - 100])
    yield tmp_path / 'truncated.mcap', 'truncated'
    (tmp_path / 'random.mcap').write_bytes(np.random.default_rng(1).bytes(5000))
    yield tmp_path / 'random.mcap', 'not an MCAP file'
    (tmp_path / 'huge.mcap').write_bytes(MAGIC + b'\x01' + b'\xff' * 8 + b'\x00' * 30 + MAGIC)
    yield tmp_path / 'huge.mcap', 'corrupt'
    with open(tmp_path / 'profile.mcap', 'wb') as stream:
        writer = McapWriter(stream)
        writer.start(profile='ros1', library='test')
        writer.finish()
    yield tmp_path / 'profile.mcap', 'profile'
    with open(tmp_path / 'noschema.mcap', 'wb') as stream:
        writer = McapWriter(stream)
        writer.start(profile='ros2', library='test')
        channel = writer.register_channel('/odom', 'cdr', 3)
        writer.add_message(channel, T0, b'\x00\x01\x00\x00', T0, 1)
        writer.finish()
    yield tmp_path / 'noschema.mcap', 'missing schema 3'
    (tmp_path / 'nothing').mkdir()
    yield tmp_path / 'nothing', 'no metadata.yaml'
    yield tmp_path / 'does_not_exist', 'no such bag'
    (tmp_path / 'empty_file.mcap').write_bytes(b'')
    yield tmp_path / 'empty_file.mcap', 'empty file'
    shutil.copytree(tmp_path / 'good', tmp_path / 'lost')
    os.remove(tmp_path / 'lost' / 'good_0.mcap')
    yield tmp_path / 'lost', 'missing'


def test_bad_inputs_give_one_line_errors(tmp_path, capsys):
    for path, words in bad_inputs(tmp_path):
        with pytest.raises(BagError, match=words) as info:
            BagReader(path)
        assert '\n' not in str(info.value)
        code, out, err = run_cli(['bag', 'info', str(path)], capsys)
        assert code == 2, path
        assert err.startswith('fsmc: error: ') and err.count('\n') == 1, err
        assert words in err


def test_bag_with_topics_and_no_messages_is_read(tmp_path, capsys):
    with BagWriter(tmp_path / 'empty') as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
    with BagReader(tmp_path / 'empty') as reader:
        assert reader.message_count == 0 and reader.topics['/odom'].count == 0
        assert list(reader.messages()) == []
    code, out, err = run_cli(['bag', 'info', str(tmp_path / 'empty')], capsys)
    assert code == 0 and 'Messages:          0' in out and '/odom' in out, err


def test_directory_without_metadata_reads_its_mcap(tmp_path):
    msgs = write_bag(tmp_path / 'b', n=30)
    os.remove(tmp_path / 'b' / 'metadata.yaml')
    with BagReader(tmp_path / 'b') as reader:
        assert [bytes(m[2]) for m in reader.messages()] == msgs


def test_recover_keeps_the_run_config_record(tmp_path):
    """A killed `fsmc sim`-style bag keeps its fsmc_ros metadata record through recovery."""
    from fsmc_ros.bag import cdr
    from fsmc_ros.bag.runconfig import bag_config, config_record, RECORD
    from fsmc_ros.core.config import load_config
    config = load_config(None, {'scenario.threshold': 0.3})
    with BagWriter(tmp_path / 'run', chunk_period=0.1) as writer:
        writer.add_metadata(RECORD, config_record(config))
        writer.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        for i in range(100):
            writer.write('/cmd_vel', cdr.encode('geometry_msgs/msg/Twist', {}),
                         T0 + i * 10_000_000)
    data = (tmp_path / 'run' / 'run_0.mcap').read_bytes()
    (tmp_path / 'killed.mcap').write_bytes(data[:len(data) // 2])
    counts = recover(tmp_path / 'killed.mcap', tmp_path / 'fixed')
    assert 0 < counts['/cmd_vel'] < 100
    with BagReader(tmp_path / 'fixed') as reader:
        assert bag_config(reader) == config
        assert [name for name, _ in reader.metadata_records] == [RECORD, 'rosbag2']
