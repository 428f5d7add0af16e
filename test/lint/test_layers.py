"""
Every module imports only what its folder's row in doc/architecture.md allows.

A static check: each module's import statements (at any depth, a function's too) are
read from its source, nothing is imported. The table is the one in the document, so the
document and the code cannot drift apart.
"""

import ast
from pathlib import Path
import re

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / 'skin_reflex'
# the ROS Python packages: rclpy and its kin, and every interface package
ROS = re.compile(r'^(rclpy|rcl_\w+|rosidl_\w+|ament_index_python|launch\w*|\w+_msgs|\w+_srvs|'
                 r'\w+_interfaces)$')
PYBULLET = re.compile(r'^pybullet(_data|_utils)?$')


def allowed():
    """Return {folder: (package folders it may import, ROS allowed, pybullet allowed)}."""
    text = (ROOT / 'doc' / 'architecture.md').read_text(encoding='utf-8')
    section = text.split('### The allowed imports', 1)[1].split('\n#', 1)[0]
    table = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if len(cells) == 4 and cells[0].startswith('`'):
            folder = cells[0].strip('`/')
            table[folder] = (set(re.findall(r'`(\w+)/`', cells[1])), cells[2] == 'yes',
                             cells[3] == 'yes')
    return table


def imports(path):
    """Return the absolute module names a module imports, and the line of each."""
    tree = ast.parse(path.read_text(encoding='utf-8'), str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f'{path}:{node.lineno}: a relative import'
            found.append((node.module, node.lineno))
    return found


def folder_of(path):
    parts = path.relative_to(PACKAGE).parts
    return parts[0] if len(parts) > 1 else None


def test_the_table_names_every_folder_of_the_package():
    folders = {p.name for p in PACKAGE.iterdir() if (p / '__init__.py').exists()}
    assert set(allowed()) == folders


def test_every_module_imports_only_what_its_folder_may():
    table = allowed()
    wrong = []
    for path in sorted(PACKAGE.rglob('*.py')):
        folder = folder_of(path)
        for module, line in imports(path):
            top, _, rest = module.partition('.')
            where = f'{path.relative_to(ROOT)}:{line}: {module}'
            if folder is None:      # the package's own __init__ and __main__
                if top == 'skin_reflex' and rest.split('.')[0] != 'cli':
                    wrong.append(f'{where} (the package itself imports cli/ only)')
                continue
            may, ros, pybullet = table[folder]
            if top == 'skin_reflex':
                used = rest.split('.')[0]
                if used != folder and used not in may:
                    wrong.append(f'{where} ({folder}/ may import {sorted(may)})')
            elif ROS.match(top) and not ros:
                wrong.append(f'{where} ({folder}/ imports no ROS)')
            elif PYBULLET.match(top) and not pybullet:
                wrong.append(f'{where} ({folder}/ imports no pybullet)')
    assert not wrong, '\n'.join(wrong)


def test_the_check_finds_an_import_against_the_table(tmp_path):
    # the check's own parts on a module that breaks the rule: core/ importing rclpy
    module = tmp_path / 'bad.py'
    module.write_text('def f():\n    from rclpy.node import Node\n    import skin_reflex.ros\n')
    found = dict(imports(module))
    may, ros, _ = allowed()['core']
    assert ROS.match('rclpy') and not ros
    assert found == {'rclpy.node': 2, 'skin_reflex.ros': 3} and 'ros' not in may
