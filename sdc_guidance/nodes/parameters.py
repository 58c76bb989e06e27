"""Declaring and validating ROS parameters: a bad value stops start-up naming the parameter.

Every parameter either applies live or is read-only (``Spec.read_only``): rclpy then refuses
``ros2 param set`` with the reason, so no value is ever accepted and ignored.  Live sets go
through :func:`apply_live`: the whole request is validated before any of it is used.

:class:`Spec` and its checks live in the ROS-free :mod:`sdc_guidance.parameter_spec` (the
command line checks ``--set`` values with them before any node starts); this module
re-exports it and turns specs into ROS declarations.
"""
from __future__ import annotations

from typing import Any, Iterable

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

from sdc_guidance.errors import ParameterError  # noqa: F401 (re-exported)
from sdc_guidance.parameter_spec import Spec, as_declared  # Spec re-exported


def descriptor(spec: Spec) -> ParameterDescriptor:
    """The ROS descriptor of ``spec``: its description, choices, read-only flag and
    number range (so tools such as ``ros2 param describe`` show them)."""
    text = spec.description
    if spec.choices:
        text += f" (one of: {', '.join(spec.choices)})"
    if spec.read_only:
        text += ' [read-only: fixed at start-up]'
    d = ParameterDescriptor(description=text, read_only=spec.read_only)
    big = 1e300
    if isinstance(spec.default, bool) or spec.low is None and spec.high is None:
        return d
    if isinstance(spec.default, int):
        low = int(spec.low) if spec.low is not None else -2**62
        high = int(spec.high) if spec.high is not None else 2**62
        d.integer_range = [IntegerRange(from_value=low, to_value=high, step=0)]
    elif isinstance(spec.default, float):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(spec.low if spec.low is not None else -big),
            to_value=float(spec.high if spec.high is not None else big), step=0.0)]
    return d


def declare(node: Node, specs: Iterable[Spec]) -> dict[str, Any]:
    """Declare every parameter on ``node`` and return the validated values.

    Raises
    ------
    ParameterError
        Naming the first invalid parameter (wrong type, out of range, unknown choice).
    """
    values = {}
    for spec in specs:
        try:
            param = node.declare_parameter(spec.name, spec.default, descriptor(spec))
        except Exception as exc:  # rclpy raises several types: wrong type, out of range
            raise ParameterError(f"parameter '{spec.name}': {exc}") from exc
        values[spec.name] = spec.check(as_declared(spec, param.value))
    return values


def apply_live(node: Node, specs: Iterable[Spec], params: dict[str, Any]) -> None:
    """Apply run-time sets of the live parameters among ``specs`` to ``params``.

    ``params`` is the dict :func:`declare` returned (code reading it at use time is then live).
    One callback validates each request as a whole: every value by its :meth:`Spec.check`,
    then the request by ``node.validate_parameters(new, changed)`` if the node defines it
    (cross-parameter checks, e.g. a policy table against ``speed``; it raises
    :class:`ParameterError` to refuse, and may prepare what the change needs).  Only then are
    the values written into ``params`` and ``node.on_parameters_changed(changed)`` called to
    rebuild what depends on them (timers, the law).  A refused request changes nothing and
    its reason names the parameter.  If the node defines ``complete_parameters(request) ->
    dict``, what it returns joins the request for the names the request does not set (a
    policy-table swap moves the parameters the table was solved for).  A managed node
    (:mod:`sdc_guidance.nodes.managed`) that is not configured only stores the checked
    values.  Read-only parameters never get here: rclpy refuses them first.  Parameters not
    in ``specs`` (``use_sim_time``) are left to rclpy.

    Register it after :func:`declare`: rclpy also calls the callback for declarations.
    """
    by_name = {spec.name: spec for spec in specs}

    def on_set(parameters) -> SetParametersResult:
        changed = {}
        try:
            for param in parameters:
                spec = by_name.get(param.name)
                if spec is not None:
                    changed[spec.name] = spec.check(as_declared(spec, param.value))
            # a managed node that is not configured only stores the values: configure
            # validates them together and builds from them
            built = getattr(node, 'configured', True)
            if changed and built:
                validate = getattr(node, 'validate_parameters', None)
                if validate is not None:
                    validate({**params, **changed}, changed)
        except ValueError as exc:   # ParameterError, and the core's own checks
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:  # noqa: BLE001 - raised here it would end the node's executor
            return SetParametersResult(successful=False, reason=f'{type(exc).__name__}: {exc}')
        if changed:
            params.update(changed)
            hook = getattr(node, 'on_parameters_changed', None)
            if hook is not None and built:
                hook(changed)
            node.get_logger().info('parameters now ' + ', '.join(
                f'{k}={v!r}' for k, v in changed.items()))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)

    complete = getattr(node, 'complete_parameters', None)
    if complete is None:
        return

    def pre_set(parameters: list) -> list:
        """Add what ``node.complete_parameters(request)`` derives from the request (a policy
        table's speed, ...) for the names it does not set itself, so they change with it."""
        request = {p.name: p.value for p in parameters}
        try:
            extra = complete(request) if getattr(node, 'configured', True) else {}
        except Exception:  # noqa: BLE001 - raised here it would end the node's executor
            extra = {}                  # on_set refuses the request, naming the parameter
        return [*parameters, *(Parameter(name, value=as_declared(by_name[name], value))
                               for name, value in extra.items() if name not in request)]

    node.add_pre_set_parameters_callback(pre_set)


def use_sim_time_read_only(node: Node, why: str) -> None:
    """Make rclpy's own ``use_sim_time`` read-only on ``node`` (a clock source, or a node
    that decides at start-up how it follows the clock), saying ``why`` in its description."""
    node.set_descriptor('use_sim_time', ParameterDescriptor(
        type=node.describe_parameter('use_sim_time').type, read_only=True,
        description=f'use /clock as the node clock [read-only: {why}]'))
