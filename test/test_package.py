"""Package-level checks: the core needs no ROS, colcon builds the package."""

import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORE = ['core.model', 'core.observer', 'core.controller', 'core.defaults', 'params.table',
        'params.scenario', 'params.nodes', 'sim.plants', 'sim.faults', 'sim.disturbances',
        'sim.noise', 'sim.references', 'sim.simulate', 'sim.batch', 'analysis.stability',
        'analysis.metrics', 'analysis.report', 'live.loop', 'bags.analyze', 'bags.replay',
        'bench.benchmark', 'bench.montecarlo', 'cli']
EXECUTABLES = ['dtdo', 'controller', 'quad_plant_sim', 'reference', 'recorder', 'demo']


def test_core_imports_without_rclpy():
    code = ('import sys\n'
            'class Block:\n'
            '    def find_spec(self, name, path=None, target=None):\n'
            '        if name.split(".")[0] in ("rclpy", "rosidl_runtime_py", "sensor_msgs"):\n'
            '            raise ImportError("blocked " + name)\n'
            'sys.meta_path.insert(0, Block())\n'
            + ''.join(f'import dtdo_attitude.{m}\n' for m in CORE)
            + 'from dtdo_attitude.sim.simulate import simulate\n'
              'from dtdo_attitude.params import scenario\n'
              'r = simulate(scenario.load("paper", {"duration": 1.0}))\n'
              'assert "rclpy" not in sys.modules\n'
              'print("ok", len(r.t))\n')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, cwd=ROOT,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == 'ok 100'


def test_package_xml_is_format_3_ament_python_with_maintainer():
    root = ET.parse(os.path.join(ROOT, 'package.xml')).getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'dtdo_attitude'
    assert root.find('export/build_type').text == 'ament_python'
    m = root.find('maintainer')
    assert '@' in m.get('email') and m.text.strip()
    deps = {e.text for e in root.findall('exec_depend')}
    assert {'rclpy', 'sensor_msgs', 'geometry_msgs', 'std_srvs', 'diagnostic_msgs'} <= deps


def test_colcon_build_installs_executables_where_ros2_run_looks(tmp_path):
    colcon = shutil.which('colcon') or os.path.join(os.path.dirname(sys.executable), 'colcon')
    src = tmp_path / 'src' / 'dtdo_attitude'
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', 'runs', '__pycache__', '*.egg-info',
        '.hypothesis', '.pytest_cache'))
    env = dict(os.environ)
    env['PATH'] = os.path.dirname(sys.executable) + os.pathsep + env.get('PATH', '')
    r = subprocess.run([colcon, 'build', '--base-paths', str(tmp_path / 'src'),
                        '--build-base', str(tmp_path / 'build'),
                        '--install-base', str(tmp_path / 'install')],
                       capture_output=True, text=True, cwd=tmp_path, env=env, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    lib = tmp_path / 'install' / 'dtdo_attitude' / 'lib' / 'dtdo_attitude'
    for exe in EXECUTABLES:
        assert (lib / exe).is_file(), sorted(os.listdir(lib))
        assert os.access(lib / exe, os.X_OK)
    share = tmp_path / 'install' / 'dtdo_attitude' / 'share' / 'dtdo_attitude'
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'scenarios' / 'paper.yaml').is_file()
    for f in ('LICENSE', 'CHANGELOG.rst', 'launch/sim.launch.py', 'launch/multi.launch.py'):
        assert (share / f).is_file(), f
    # Every file the launch file names is installed where it looks for it.
    text = (share / 'launch' / 'sim.launch.py').read_text()
    named = set(re.findall(r"'([a-z_]+\.yaml)'", text))
    assert named >= {'quad_plant_sim.yaml', 'controller.yaml', 'reference.yaml', 'recorder.yaml'}
    for name in named:
        assert (share / 'config' / name).is_file(), name
    default = re.search(r"'airframe', default_value='([a-z0-9_]+)'", text).group(1)
    for airframe in {default, 'crazyflie', 'px4_sih', 'hummingbird'}:
        assert (share / 'config' / 'airframes' / f'{airframe}.yaml').is_file(), airframe
    # The installed package finds its own share folder without the ament index (an overlay
    # whose prefix is not on AMENT_PREFIX_PATH, as `make` in a colcon test sets it).
    site = next((tmp_path / 'install' / 'dtdo_attitude' / 'lib').glob('python3*/site-packages'))
    bare = {k: v for k, v in env.items() if k not in ('AMENT_PREFIX_PATH', 'PYTHONPATH')}
    r = subprocess.run([sys.executable, '-c', 'from dtdo_attitude.params.scenario import '
                        'config_dir; print(config_dir())'], capture_output=True, text=True,
                       cwd=tmp_path, env=dict(bare, PYTHONPATH=str(site)), timeout=120)
    assert r.stdout.strip() == str(share / 'config'), r.stdout + r.stderr
    multi = (share / 'launch' / 'multi.launch.py').read_text()  # includes sim.launch.py
    assert "'launch', 'sim.launch.py'" in multi and 'vehicle_namespaces' in multi
    assert (tmp_path / 'install' / 'dtdo_attitude' / 'share' / 'ament_index' / 'resource_index'
            / 'packages' / 'dtdo_attitude').is_file()


def test_public_names_load_from_the_package_without_ros():
    code = ('import sys, dtdo_attitude as d\n'
            'assert "numpy" not in sys.modules\n'
            'r = d.simulate(d.load_scenario("paper", {"duration": 0.5}))\n'
            'assert isinstance(d.DtdoController(d.QuadModel(), d.DtdoGains()), object)\n'
            'assert "rclpy" not in sys.modules and sorted(d.__all__) == d.__all__\n'
            'print(len(r.t), r.metrics().diverged)\n')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, cwd=ROOT,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ['50', 'False']
