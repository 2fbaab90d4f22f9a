"""
Recorder faults over a real localhost DDS graph: signals, SIGKILL, unwritable and full disks.

The recorder runs as a subprocess (``python -m fsmc_ros.nodes.recorder``) on a domain and
topics of its own. A full disk is a 1 MB tmpfs mounted under the test directory (the tests
run as root); where mounting is not allowed, ``RLIMIT_FSIZE`` with SIGXFSZ ignored makes the
writes fail with EFBIG instead.
"""

import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
DOMAIN_ID = 196
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)

import contextlib  # noqa: E402
import resource  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
import yaml  # noqa: E402

from conftest import DEADLINE_S, wait_recorder, wait_recording  # noqa: E402
from fsmc_ros.bag import BagReader, cdr  # noqa: E402
from fsmc_ros.topics import RECORDER_COUNTS  # noqa: E402

pytestmark = pytest.mark.graph

ENV = dict(os.environ)
TOPIC = '/fsmc_rel_rec/samples'  # + a suffix per test: a killed recorder's reader lingers
DIAG = '/diagnostics'
FSMC = os.path.join(os.path.dirname(sys.executable), 'fsmc')
DEEP = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                  reliability=ReliabilityPolicy.RELIABLE)


def start(output, topic, env=ENV, preexec_fn=None, flush=0.5):
    args = [sys.executable, '-m', 'fsmc_ros.nodes.recorder', '--ros-args',
            '-p', f'output:={output}', '-p', f'topics:=[{topic}]',
            '-p', f'chunk_flush_period:={flush}']
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=preexec_fn)


def publish(node, pub, seconds, rate_hz=100.0, width=1, spin=False, rng=None, first=0):
    """Publish ``[i, noise...]`` arrays at a fixed rate, i from ``first``; return send times."""
    sent = []
    start_time = time.monotonic()
    for i in range(int(seconds * rate_hz)):
        delay = start_time + i / rate_hz - time.monotonic()
        if spin:
            node.executor_for_test.spin_once(timeout_sec=max(delay, 0.0))
        elif delay > 0:
            time.sleep(delay)
        msg = Float64MultiArray()
        values = np.zeros(width) if rng is None else rng.standard_normal(width)
        values[0] = float(first + i)
        msg.data = values.tolist()
        pub.publish(msg)
        sent.append(time.monotonic())
    return sent


def indices(bag):
    """Return the index carried by every recorded message, in order (strict read)."""
    with BagReader(bag) as reader:
        return [int(cdr.decode('std_msgs/msg/Float64MultiArray', m[2])['data'][0])
                for m in reader.messages()]


@contextlib.contextmanager
def publisher(node, topic, qos=DEEP):
    pub = node.create_publisher(Float64MultiArray, topic, qos)
    try:
        yield pub
    finally:
        node.destroy_publisher(pub)


def stop(proc, sig=signal.SIGINT, timeout=DEADLINE_S):
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err.decode()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_gives_a_finished_bag_with_every_message(node, tmp_path, sig):
    bag = tmp_path / 'bag'
    topic = f'{TOPIC}_{sig.name.lower()}'
    with publisher(node, topic) as pub:
        proc = start(bag, topic)
        try:
            wait_recording(node, [pub], proc, bag)
            sent = publish(node, pub, 1.5)
            # the recorder's own count, not a sleep: under load it was still behind at 0.5 s
            wait_recorder(node, proc, bag, {f'{topic} messages': len(sent)})
        finally:
            code, err = stop(proc, sig)
    assert code == 0 and 'Traceback' not in err, err
    assert indices(bag) == list(range(len(sent)))  # strict mode: summary and footer
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['message_count'] == len(sent) == 150


def test_sigkill_then_recover_keeps_everything_older_than_one_second(node, tmp_path):
    bag = tmp_path / 'killed'
    with publisher(node, TOPIC + '_kill') as pub:
        proc = start(bag, TOPIC + '_kill')
        try:
            wait_recording(node, [pub], proc, bag)
            sent = publish(node, pub, 3.0)
            kill_time = time.monotonic()
            proc.kill()
            proc.wait(timeout=10)
        finally:
            stop(proc)
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(Exception, match='unfinished'):
        BagReader(bag)
    fixed = tmp_path / 'fixed'
    result = subprocess.run([FSMC, 'bag', 'recover', str(bag), str(fixed)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    got = indices(fixed)
    old = [i for i, t in enumerate(sent) if t < kill_time - 1.0]
    assert len(old) > 150
    assert got == list(range(len(got))) and len(got) >= len(old), (len(got), len(old))
    assert f'recovered {len(got)} messages' in result.stdout


@contextlib.contextmanager
def tmpfs(path, options):
    """Mount a tmpfs at ``path``; yield False (and mount nothing) where that is refused."""
    path.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', options, 'tmpfs', str(path)],
                          capture_output=True)
    try:
        yield done.returncode == 0
    finally:
        if done.returncode == 0:
            subprocess.run(['umount', '-l', str(path)], check=False)


def unwritable_outputs(tmp_path, stack):
    blocker = tmp_path / 'a_file'
    blocker.write_text('x')
    yield blocker / 'bag', 'cannot create bag'
    existing = tmp_path / 'existing'
    existing.mkdir()
    yield existing, 'refusing to overwrite'
    yield '/proc/fsmc_rel_rec/bag', 'cannot create bag'
    if stack.enter_context(tmpfs(tmp_path / 'ro', 'ro,size=64k')):
        yield tmp_path / 'ro' / 'bag', 'Read-only file system'


def test_unwritable_output_is_a_clear_error_at_start(tmp_path):
    with contextlib.ExitStack() as stack:
        for output, words in unwritable_outputs(tmp_path, stack):
            started = time.monotonic()
            proc = subprocess.run(
                [sys.executable, '-m', 'fsmc_ros.nodes.recorder', '--ros-args', '-p',
                 f'output:={output}'], env=ENV, capture_output=True, text=True, timeout=30)
            errors = [line for line in proc.stderr.splitlines() if 'recorder: error:' in line]
            assert proc.returncode != 0, output
            assert len(errors) == 1 and words in errors[0], proc.stderr
            assert 'Traceback' not in proc.stderr
            assert time.monotonic() - started < 30


def _limit_file_size(limit):
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


def _bytes_under(path):
    """Return the bytes of the files under ``path``."""
    return sum(f.stat().st_size for f in path.rglob('*') if f.is_file())


def test_disk_full_while_recording_is_reported_not_silent(node, tmp_path):
    """The write fails mid-run: ERROR on /diagnostics, non-zero exit, the rest recoverable."""
    statuses = []

    def on_diag(msg):
        statuses.extend(s for s in msg.status if s.name == 'recorder')

    sub = node.create_subscription(DiagnosticArray, DIAG, on_diag, 10)
    # the recorder's own counts meanwhile, for a failure's message: whether the samples
    # reached it (a fresh-clone suite once saw none written in 60 s)
    counts: dict = {}

    def on_counts(msg):
        for status in msg.status:
            if status.name == 'recorder':
                counts.update({kv.key: kv.value for kv in status.values})

    counts_sub = node.create_subscription(DiagnosticArray, RECORDER_COUNTS, on_counts, 10)
    rng = np.random.default_rng(0)
    with contextlib.ExitStack() as stack:
        mounted = stack.enter_context(tmpfs(tmp_path / 'small', 'size=1m'))
        if mounted:
            bag, env, preexec, reason = tmp_path / 'small' / 'bag', ENV, None, 'disk full'
        else:  # a file-size limit instead; no DDS shared memory, whose files it would hit
            env = dict(ENV, FASTDDS_BUILTIN_TRANSPORTS='UDPv4')
            bag, preexec, reason = tmp_path / 'bag', _limit_file_size(1 << 20), 'too large'
        with publisher(node, TOPIC + '_full') as pub:
            proc = start(bag, TOPIC + '_full', env=env, preexec_fn=preexec, flush=0.2)
            try:
                wait_recording(node, [pub], proc, bag)
                # 8 kB of noise per message at 100 Hz: ~0.8 MB/s that zstd cannot shrink,
                # published until the third ERROR (with a deadline), not for a fixed time: the
                # disk fills once the recorder has taken 1 MB, later on a loaded machine, and
                # in the suite a 4 s burst once reached the recorder short of 1 MB
                sent: list = []
                t0 = time.monotonic()
                deadline = t0 + DEADLINE_S
                while len(statuses) < 3 and time.monotonic() < deadline and proc.poll() is None:
                    if len(statuses) == 0:
                        sent += publish(node, pub, 0.5, width=1000, spin=True, rng=rng,
                                        first=len(sent))
                    else:
                        node.executor_for_test.spin_once(timeout_sec=0.1)
                # what the loop ended on, for a failure's message (CI once saw no ERROR)
                ended = (f'{len(sent)} messages sent over {time.monotonic() - t0:.1f} s, the '
                         f'recorder\'s exit code before the stop {proc.poll()}, '
                         f'{_bytes_under(bag.parent) / 1e6:.2f} MB written, the publisher\'s '
                         f'subscribers {pub.get_subscription_count()}, the recorder\'s last '
                         f'counts {counts}; ')
            finally:
                code, err = stop(proc)
                node.destroy_subscription(sub)
                node.destroy_subscription(counts_sub)
        assert statuses, 'no ERROR on /diagnostics: ' + ended + err
        assert len(statuses) >= 3, 'the ERROR is said once, a late monitor misses it'
        assert statuses[0].level == DiagnosticStatus.ERROR
        assert reason in statuses[0].message and str(bag) in statuses[0].hardware_id
        assert code != 0 and 'Traceback' not in err
        errors = [line for line in err.splitlines() if 'recorder: error:' in line]
        assert len(errors) == 1 and reason in errors[0], err
        fixed = tmp_path / 'fixed'
        result = subprocess.run([FSMC, 'bag', 'recover', str(bag), str(fixed)],
                                capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    got = indices(fixed)
    assert 0 < len(got) < len(sent) and got == list(range(len(got)))
