"""The application layer reaches node code (and so rclpy) only where it must, by design.

test_core_is_ros_free.py checks that every app module imports without ROS; this checks that
it does so because node modules are imported in three named functions only, not in whichever
function happens to need one: the nodes' parameter declarations
(``node_specs.declared_specs``), the generator of docs/parameters.md and ``sdc-guidance
replay``, which runs the replay node in its own process.  At module level an app module may
import only :mod:`sdc_guidance.nodes.entry`, which imports the standard library alone.
"""
from __future__ import annotations

import ast
from pathlib import Path

APP = Path(__file__).resolve().parents[1] / 'sdc_guidance' / 'app'

#: (app module, function) -> why it imports node code.
NODE_IMPORTS = {
    ('node_specs', 'declared_specs'): "reads a node's PARAMETERS",
    ('parameter_docs', 'node_parameters'): "documents every node's PARAMETERS",
    ('cli', '_replay'): 'runs the replay node in this process',
}
#: Node modules an app module may import at module level: no rclpy in them.
MODULE_LEVEL = {'sdc_guidance.nodes.entry'}


def _node_module(node: ast.AST) -> str | None:
    """The node module ``node`` imports (``import``, ``from ... import``,
    ``importlib.import_module(f'sdc_guidance.nodes.{x}')``), None for anything else."""
    if isinstance(node, ast.ImportFrom):
        names = [node.module or '']
    elif isinstance(node, ast.Import):
        names = [alias.name for alias in node.names]
    elif isinstance(node, ast.Call) and getattr(node.func, 'attr', None) == 'import_module' \
            and node.args:
        first = node.args[0]
        text = first.values[0] if isinstance(first, ast.JoinedStr) and first.values else first
        names = [text.value] if isinstance(text, ast.Constant) and \
            isinstance(text.value, str) else []
    else:
        return None
    return next((n for n in names if n.startswith('sdc_guidance.nodes')), None)


def _imports(path: Path) -> list[tuple[str | None, str]]:
    """(enclosing top-level function or None, node module) for every node import of
    ``path``."""
    found = []
    for top in ast.parse(path.read_text(encoding='utf-8')).body:
        function = top.name if isinstance(top, (ast.FunctionDef, ast.AsyncFunctionDef)) \
            else None
        for node in ast.walk(top):
            module = _node_module(node)
            if module is not None:
                found.append((function, module))
    return found


def test_app_modules_import_node_code_only_in_the_named_functions():
    seen = set()
    for path in sorted(APP.rglob('*.py')):
        name = path.relative_to(APP).with_suffix('').as_posix().replace('/', '.')
        for function, module in _imports(path):
            if function is None:
                assert module in MODULE_LEVEL, f'{name} imports {module} at module level'
            else:
                assert (name, function) in NODE_IMPORTS, \
                    f'{name}.{function} imports {module}: read node specs through ' \
                    'sdc_guidance.app.node_specs.declared_specs'
                seen.add((name, function))
    assert seen == set(NODE_IMPORTS)     # each named function still needs its import
