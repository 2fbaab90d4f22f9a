"""`colcon build` in a temporary workspace; each installed node executable starts and stops."""

import ast
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from fsmc_ros.nodes.process import localhost_env  # noqa: E402
from test_nodes_units import Graph  # noqa: E402

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
NODES = ('trajectory_generator', 'kinematic_controller', 'dynamic_controller',
         'simulated_plant')
COLCON = Path(sys.executable).with_name('colcon')
SOURCES = ('fsmc_ros', 'config', 'launch', 'resource', 'setup.py', 'setup.cfg',
           'package.xml', 'README.md')


@pytest.fixture(scope='module')
def install(tmp_path_factory):
    if not COLCON.exists():
        pytest.skip('colcon is not installed in this environment')
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'fsmc_ros'
    src.mkdir(parents=True)
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name,
                            ignore=shutil.ignore_patterns('__pycache__', '*.egg-info'))
        elif path.exists():
            shutil.copy2(path, src / name)
    out = subprocess.run([str(COLCON), 'build', '--base-paths', str(ws / 'src'),
                          '--build-base', str(ws / 'build'), '--install-base',
                          str(ws / 'install')], cwd=ws, capture_output=True, text=True,
                         timeout=240, env=localhost_env())
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    return ws / 'install'


def test_colcon_installs_every_node_executable(install):
    # what setup.py installs: every node's script (read, not imported: it calls setup())
    tree = ast.parse((ROOT / 'setup.py').read_text(encoding='utf-8'))
    all_nodes = next(ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
                     and getattr(n.targets[0], 'id', '') == 'NODES')
    assert set(NODES) < set(all_nodes) and {'live_view', 'excitation'} <= set(all_nodes)
    lib = install / 'fsmc_ros' / 'lib' / 'fsmc_ros'
    for name in all_nodes:
        assert (lib / name).is_file(), name
        assert (lib / name).stat().st_mode & 0o111, f'{name} is not executable'
    share = install / 'fsmc_ros' / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'fsmc_ros').exists()
    assert (share / 'fsmc_ros' / 'config' / 'paper.yaml').exists()
    assert (share / 'fsmc_ros' / 'launch' / 'fsmc_graph.launch.py').exists()


def test_installed_nodes_start_and_stop_on_sigint(install):
    lib = install / 'fsmc_ros' / 'lib' / 'fsmc_ros'
    site = next((install / 'fsmc_ros' / 'lib').glob('python3*/site-packages'))
    env = localhost_env()
    env['ROS_DOMAIN_ID'] = '170'
    env['PYTHONPATH'] = str(site)
    env['AMENT_PREFIX_PATH'] = str(install / 'fsmc_ros')
    procs = {n: subprocess.Popen([str(lib / n)], env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True) for n in NODES}
    probe = Graph(170)
    try:
        assert probe.spin_until(lambda: set(NODES) <= set(probe.probe.get_node_names()),
                                timeout=30.0), probe.probe.get_node_names()
        time.sleep(0.5)
        for p in procs.values():
            assert p.poll() is None
            p.send_signal(signal.SIGINT)
        for name, p in procs.items():
            _, err = p.communicate(timeout=10)
            assert p.returncode == 0, (name, err)
            assert 'Traceback' not in err, (name, err)
    finally:
        probe.close()
        for p in procs.values():
            if p.poll() is None:
                p.kill()


def test_launch_file_parses_without_the_launch_packages():
    import ast
    path = ROOT / 'launch' / 'fsmc_graph.launch.py'
    tree = ast.parse(path.read_text(encoding='utf-8'))
    functions = [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert functions == ['generate_launch_description']
    # every import of the launch packages is inside the function (lazy)
    assert not [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    text = path.read_text(encoding='utf-8')
    for name in NODES:
        assert name in text
