"""Imports point one way, and the ROS-free layers import without rclpy."""
import ast
import subprocess
import sys

from conftest import ROOT

PACKAGE = ROOT / 'tethernet_ros'
# layer -> the layers it may import (besides itself and the base: the modules at the root,
# config, errors, interface, reference and the package's __init__, importable by all)
ALLOWED = {
    'base': set(),
    'physics': set(),
    'control': {'physics'},
    'capture': {'physics', 'control'},
    'logs': {'physics', 'control', 'capture'},
    'plots': {'physics', 'control', 'capture', 'logs'},
    'live': {'physics', 'control', 'capture'},
    'ros': {'physics', 'control', 'capture', 'logs', 'live'},
    'rehearsal': {'physics', 'control', 'capture', 'logs', 'plots', 'live', 'ros'},
    'cli': {'physics', 'control', 'capture', 'logs', 'plots', 'live', 'ros', 'rehearsal'},
}
ROS_FREE = ('physics', 'control', 'capture', 'logs', 'live')


def _layer(parts: list[str]) -> str:
    """The layer of tethernet_ros.<parts...>: its subpackage, or the base."""
    return parts[0] if parts and parts[0] in ALLOWED else 'base'


def _imports(path):
    """Every tethernet_ros module a file imports (at any depth: lazy imports count)."""
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f'{path}: relative import'
            names = [node.module] if node.module != 'tethernet_ros' else [
                f'tethernet_ros.{a.name}' for a in node.names]
        else:
            continue
        yield from (n for n in names if n.split('.')[0] == 'tethernet_ros')


def test_every_module_imports_only_lower_layers():
    subpackages = {p.parent.name for p in PACKAGE.glob('*/__init__.py')}
    assert subpackages == set(ALLOWED) - {'base'}  # a new subpackage needs its place here
    bad, checked = [], 0
    for path in PACKAGE.rglob('*.py'):
        rel = path.relative_to(PACKAGE).with_suffix('').parts
        own = _layer(list(rel))
        for name in _imports(path):
            other = _layer(name.split('.')[1:])
            checked += 1
            if other not in ('base', own) and other not in ALLOWED[own]:
                bad.append(f'{"/".join(rel)} ({own}) imports {name} ({other})')
    assert checked > 50  # the walk did see the package's imports
    assert not bad, '\n'.join(bad)


def test_the_ros_free_layers_import_without_rclpy():
    code = (
        "import importlib, pkgutil, sys\n"
        "sys.modules['rclpy'] = None  # any import of rclpy now fails\n"
        "import tethernet_ros\n"
        "done = []\n"
        f"for layer in {ROS_FREE!r}:\n"
        "    pkg = importlib.import_module('tethernet_ros.' + layer)\n"
        "    for info in pkgutil.iter_modules(pkg.__path__, pkg.__name__ + '.'):\n"
        "        importlib.import_module(info.name)\n"
        "        done.append(info.name)\n"
        "for name in ('config', 'errors', 'interface', 'reference'):\n"
        "    importlib.import_module('tethernet_ros.' + name)\n"
        "assert 'rclpy' not in {m.split('.')[0] for m in sys.modules if sys.modules[m]}\n"
        "print(len(done))\n")
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout) >= 15  # physics, capture and logs modules, all imported


def test_the_poisoned_import_does_fail():
    """The check above can fail: a ROS module refuses to import the same way."""
    code = ("import sys; sys.modules['rclpy'] = None\n"
            "import tethernet_ros.ros.export\n")
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert proc.returncode != 0 and 'rclpy' in proc.stderr
