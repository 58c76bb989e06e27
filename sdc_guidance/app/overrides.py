"""Node parameters given on the command line (``--set node.name=value``) or in a scenario file,
checked against the specs of the node they target before any node starts.

The specs are the nodes' own (``PARAMETERS`` of each module in ``sdc_guidance/nodes/``, plus
``autostart`` of the lifecycle nodes and rclpy's ``use_sim_time``): no second list.  Values are
read as YAML, as ``ros2 param set`` and ``--ros-args -p`` read them, and checked with
:func:`~sdc_guidance.parameter_spec.check_start_value`, the rules the node applies (type,
range, choices).  An int is accepted for a float and converted, so the parameter file a node
reads holds a float (rclpy would refuse the int).  Read-only parameters are accepted: they are
set at start-up.

See Also
--------
sdc_guidance.parameter_spec.Spec : a parameter's specification.
"""
from __future__ import annotations

import datetime
import difflib
import re
from collections.abc import Mapping, Sequence
from typing import Any

import yaml

from sdc_guidance.app.node_specs import declared_specs
from sdc_guidance.errors import ParameterError, UsageError
from sdc_guidance.parameter_spec import Spec, check_start_value

__all__ = ['check_overrides', 'check_parameter_block', 'node_parameters', 'parse_value']

#: rclpy declares it on every node; none of the nodes' PARAMETERS lists it.
_USE_SIM_TIME = Spec('use_sim_time', False, 'use /clock as the node clock (rclpy)')

#: a number rcl reads as a double that YAML 1.1 (PyYAML) reads as a string: 1e3, 2E-4
_EXPONENT_FLOAT = re.compile(r'[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+')


def node_parameters(module: str) -> dict[str, Spec]:
    """What a ``--set`` may address on the node ``module`` (``'tracker'``), by name: its
    :func:`~sdc_guidance.app.node_specs.declared_specs` and rclpy's ``use_sim_time``.

    Raises :class:`UsageError` if the module is not a node with declared parameters.
    """
    specs = declared_specs(module)
    if specs is None:
        raise UsageError(f'the parameters of {module} cannot be set here')
    return {spec.name: spec for spec in (*specs, _USE_SIM_TIME)}


def parse_value(text: str) -> Any:
    """A parameter value from its command-line text, read as YAML as rcl reads it.

    ``'1'`` (quoted) is a string, ``1`` an int, ``1.0`` and ``1e3`` floats, ``true`` a bool,
    ``[a, b]`` a list; an empty text is the empty string.

    Raises
    ------
    ValueError
        The text is not a YAML scalar or list of scalars.
    """
    stripped = text.strip()
    if not stripped:
        return ''
    try:
        value = yaml.safe_load(stripped)
    except yaml.YAMLError:
        raise ValueError(f'{text!r} is not a YAML value') from None
    if isinstance(value, str) and _EXPONENT_FLOAT.fullmatch(stripped):
        return float(stripped)
    if isinstance(value, (datetime.date, datetime.datetime)):
        return stripped                 # rcl has no date type: the text stays a string
    if isinstance(value, list):
        if not all(isinstance(v, (bool, int, float, str)) for v in value):
            raise ValueError(f'{text!r} is not a list of scalars')
        return value
    if value is None or isinstance(value, dict):
        raise ValueError(f'{text!r} is not a parameter value (a scalar or a list)')
    return value


def _alternatives(names: Sequence[str]) -> str:
    """'a', 'b' or 'c'"""
    quoted = [repr(n) for n in names]
    return quoted[0] if len(quoted) == 1 else ', '.join(quoted[:-1]) + ' or ' + quoted[-1]


def _unknown(name: str, label: str, module: str, specs: Mapping[str, Spec]) -> str:
    close = difflib.get_close_matches(name, list(specs), n=3, cutoff=0.6)
    shown = label if label == module else f'{label} ({module})'
    hint = f'; did you mean {_alternatives(close)}?' if close else \
        f'; its parameters are in sdc_guidance/nodes/{module}.py'
    return f'no parameter {name!r} on {shown}' + hint


def _specs_of(label: str, nodes: Mapping[str, str]) -> dict[str, Spec]:
    if label not in nodes:
        close = difflib.get_close_matches(label, list(nodes), n=3, cutoff=0.6)
        hint = f'did you mean {_alternatives(close)}?' if close else \
            'its nodes are ' + ', '.join(nodes)
        raise UsageError(f'no node {label!r} in this run; {hint}')
    return node_parameters(nodes[label])


def _checked(label: str, name: str, value: Any, nodes: Mapping[str, str]) -> Any:
    """``value`` for parameter ``name`` of node ``label``, converted; else UsageError (its
    message without the prefix saying where the value came from)."""
    specs = _specs_of(label, nodes)
    spec = specs.get(name)
    if spec is None:
        raise UsageError(_unknown(name, label, nodes[label], specs))
    try:
        return check_start_value(spec, value)
    except ParameterError as exc:
        raise UsageError(str(exc)) from None


def check_overrides(items: Sequence[str], nodes: Mapping[str, str],
                    default_node: str) -> dict[str, dict[str, object]]:
    """Check the command line's ``--set`` items against the parameters of the run's nodes.

    Parameters
    ----------
    items : sequence of str
        ``node.name=value`` or ``name=value`` (then for ``default_node``); a parameter name
        may itself hold dots (``burst.num_messages``).  The last item for a name wins.
    nodes : mapping of str to str
        The run's nodes: label (``'tracker'``, ``'agent1'``) -> module and executable name in
        ``sdc_guidance/nodes/`` (``'tracker'``, ``'formation_agent'``).
    default_node : str
        The label a bare ``name=value`` sets.

    Returns
    -------
    dict of str to dict
        Label -> {parameter name: value} for every label of ``nodes`` (empty if nothing is set
        on it); values converted to the parameter's type (an int given for a float is a float).

    Raises
    ------
    UsageError
        One line naming the item and what is wrong, e.g. ``--set tracker.sped=12: no
        parameter 'sped' on tracker; did you mean 'speed'?``.

    Examples
    --------
    >>> check_overrides(['speed=12', 'simulator.seed=3'],
    ...                 {'tracker': 'tracker', 'simulator': 'simulator'}, 'tracker')
    {'tracker': {'speed': 12.0}, 'simulator': {'seed': 3}}
    """
    if default_node not in nodes:
        raise ValueError(f'default_node {default_node!r} is not one of the nodes {list(nodes)}')
    result: dict[str, dict[str, object]] = {label: {} for label in nodes}
    for item in items:
        name, equals, text = item.partition('=')
        name = name.strip()
        where = f'--set {item}'
        if not equals or not name:
            raise UsageError(f'{where}: expected NODE.NAME=VALUE or NAME=VALUE')
        head, dot, rest = name.partition('.')
        if dot and head in nodes and rest:
            label, parameter = head, rest
        elif dot and head not in nodes and name not in node_parameters(nodes[default_node]) \
                and difflib.get_close_matches(head, list(nodes), n=1, cutoff=0.6):
            label, parameter = head, rest         # a misspelt node: say so
        else:
            label, parameter = default_node, name
        try:
            value = parse_value(text)
        except ValueError as exc:
            raise UsageError(f'{where}: {exc}') from None
        try:
            result[label][parameter] = _checked(label, parameter, value, nodes)
        except UsageError as exc:
            raise UsageError(f'{where}: {exc}') from None
    return result


def check_parameter_block(node_label: str, block: Any, nodes: Mapping[str, str],
                          source: str = 'scenario') -> dict[str, object]:
    """Check a scenario file's block of parameters for one node.

    Parameters
    ----------
    node_label : str
        The label of the node in the run (a key of ``nodes``).
    block : mapping of str to value, or None
        Parameter name -> value, as ``yaml.safe_load`` read it.
    nodes : mapping of str to str
        Label -> node module name, as for :func:`check_overrides`.
    source : str, optional
        Where the block comes from, for the message (the scenario file's path).

    Returns
    -------
    dict of str to object
        The block with its values converted to the parameters' types.

    Raises
    ------
    UsageError
        One line naming the file, the node and the parameter, e.g. ``config/x.yaml:
        tracker.sped: no parameter 'sped' on tracker; did you mean 'speed'?``.
    """
    if block is None:
        return {}
    if not isinstance(block, Mapping):
        raise UsageError(f'{source}: {node_label} must map parameter names to values, '
                         f'got {block!r}')
    checked = {}
    for name, value in block.items():
        where = f'{source}: {node_label}.{name}'
        if isinstance(value, (datetime.date, datetime.datetime)):
            value = value.isoformat()   # rcl has no date type: it reads the text as a string
        try:
            checked[str(name)] = _checked(node_label, str(name), value, nodes)
        except UsageError as exc:
            raise UsageError(f'{where}: {exc}') from None
    return checked
