"""Managed (lifecycle) commanding nodes, the way Nav2 servers run.

A :class:`ManagedNode` is an ``rclpy.lifecycle`` node with the standard services
(``~/change_state``, ``~/get_state``, ...) that ``ros2 lifecycle set`` and Nav2's lifecycle
manager call:

configure   loads and validates what the node needs (policy table, compiled smoother) and
            creates its publishers, subscriptions and timers (the node's :meth:`configure`);
activate    starts commanding;
deactivate  stops publishing commands (the command publishers are lifecycle publishers, and
            the nodes count what they withhold) and says so on /diagnostics, which go on;
            the latched ``<node>/ready`` signal, True only while active, turns False;
cleanup     destroys everything configure created (and the node's
            :meth:`~ManagedNode.release_resources` drops the table or law), back to
            unconfigured;
shutdown    the same, from any state, to finalized.

With ``autostart`` true (the default) the node configures and activates itself while it is
constructed, so ``ros2 run sdc_guidance tracker`` behaves as an unmanaged node, and an invalid
parameter still stops start-up with exit code 2.  Parameters are declared before configure,
so a manager can set them while the node is unconfigured; configure then validates them.
"""
from __future__ import annotations

from types import ModuleType
from typing import Iterable, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from lifecycle_msgs.srv import ChangeState
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from sdc_guidance.nodes.parameters import ParameterError, Spec, apply_live, declare

AUTOSTART = Spec('autostart', True, 'configure and activate at start-up (as an unmanaged node); '
                 'false = wait unconfigured for a lifecycle manager (~/change_state)',
                 read_only=True)

_SUCCESS = TransitionCallbackReturn.SUCCESS
_FAILURE = TransitionCallbackReturn.FAILURE


class ManagedNode(LifecycleNode):
    """Lifecycle plumbing shared by the commanding nodes.

    Subclasses implement :meth:`configure` (what their constructor built) and may extend
    :meth:`activate`, :meth:`deactivate` and :meth:`release_resources`.  They create their
    command publishers with ``create_lifecycle_publisher`` and check :attr:`active` where
    they command, counting what they withhold (:meth:`withhold`).

    Parameters
    ----------
    name : str
        Node name.
    specs : iterable of Spec
        The node's parameters; :data:`AUTOSTART` is added.  Live ones apply through
        :func:`~sdc_guidance.nodes.parameters.apply_live`.
    """

    def __init__(self, name: str, specs: Iterable[Spec], **kwargs):
        super().__init__(name, **kwargs)
        if kwargs.get('enable_communication_interface', True):
            _refuse_invalid_transitions(self)
        specs = (*specs, AUTOSTART)
        self.configured = False
        self.active = False
        self.commands_withheld = 0
        self._owned: Optional[set] = None
        self._configure_error: Optional[BaseException] = None
        self.params = declare(self, specs)
        apply_live(self, specs, self.params)
        if self.params['autostart']:
            self.trigger_configure()
            if self._configure_error is not None:
                raise self._configure_error
            self.trigger_activate()

    # ---- bodies supplied by the nodes --------------------------------------------------------
    def configure(self) -> None:
        """Load and validate, create publishers, subscriptions and timers; raise
        :class:`ParameterError` naming a bad parameter."""
        raise NotImplementedError

    def activate(self) -> None:
        """Extra work when commanding starts."""

    def deactivate(self) -> None:
        """Extra work when commanding stops (e.g. cancel a scheduled request)."""

    def release_resources(self) -> None:
        """Drop what configure loaded besides ROS entities (tables, laws, kernels)."""

    # ---- helpers for the nodes ---------------------------------------------------------------
    def withhold(self) -> bool:
        """True (and counted) if a command must not be published now: the node is inactive."""
        if self.active:
            return False
        self.commands_withheld += 1
        return True

    def with_lifecycle(self, array: DiagnosticArray) -> DiagnosticArray:
        """``array`` (the node's /diagnostics) marked with the lifecycle state; while inactive
        its status is WARN and says that commands are withheld."""
        for status in array.status:
            status.values.append(KeyValue(key='lifecycle_state',
                                          value='active' if self.active else 'inactive'))
            status.values.append(KeyValue(key='commands_withheld',
                                          value=str(self.commands_withheld)))
            if not self.active:
                status.level = DiagnosticStatus.WARN
                status.message = f'inactive: not commanding ({status.message})'
        return array

    # ---- the transitions ---------------------------------------------------------------------

    def destroy_node(self) -> None:
        """Destroy the node and its lifecycle state machine, so its DDS participant leaves.

        rclpy's ``LifecycleNode.destroy_node`` destroys the lifecycle services but not the
        state machine, which holds the node's handle: the node, and with the process's last
        node its DDS participant, then stayed alive until the process ended.  Peers saw the
        node on the graph until its lease ran out (20 s), and a process ended then
        (``os._exit``) killed the participant's threads wherever they were, maybe holding the
        shared-memory lock of a peer's port, which every peer then waited 1 s on per send.

        What configure loaded goes first (:meth:`release_resources`, in whatever state the
        node is): a table being solved in the background ends with its child process.
        """
        self.release_resources()
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()
    def _entities(self) -> set:
        return {*self.timers, *self.subscriptions, *self.publishers, *self.services,
                *self.clients, *self.guards}

    def _release_all(self) -> None:
        if self._owned is not None:
            for entity in self._entities() - self._owned:
                if entity in self.timers:
                    self.destroy_timer(entity)
                elif entity in self.subscriptions:
                    self.destroy_subscription(entity)
                elif entity in self.publishers:
                    self.destroy_lifecycle_publisher(entity)
                elif entity in self.services:
                    self.destroy_service(entity)
                elif entity in self.clients:
                    self.destroy_client(entity)
                else:
                    self.destroy_guard_condition(entity)
        self._owned = None
        # the clock's jump callback (nodes.time_jump) is not an entity of the node
        jumps = getattr(self, 'clock_jumps', None)
        if jumps is not None:
            jumps.unregister()
            self.clock_jumps = None
        self.active = self.configured = False
        self.release_resources()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._owned = self._entities()
        self._configure_error = None
        try:
            self.configure()
        except Exception as exc:   # the node stays unconfigured; a manager sees FAILURE
            self._release_all()
            if self.params['autostart']:
                self._configure_error = exc     # raised by the constructor
            elif isinstance(exc, ParameterError):
                self.get_logger().error(f'configure failed: {exc}')
            else:
                self.get_logger().error(f'configure failed: {exc!r}')
            return _FAILURE
        self.configured = True
        self.get_logger().info('configured')
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_activate(state)    # enables the lifecycle publishers
        self.active = True
        self.activate()
        self.get_logger().info('active: commanding')
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.deactivate()
        ready = getattr(self, 'ready', None)
        if ready is not None:
            ready.withdraw()                    # ready/ says False until active again
        result = super().on_deactivate(state)
        self.get_logger().info('inactive: commands withheld')
        publish = getattr(self, 'publish_diagnostics', None)
        if publish is not None:
            publish()                           # say so now, not a period later
        return result

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release_all()
        self.get_logger().info('cleaned up')
        return _SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.active:
            self.deactivate()
        self._release_all()
        return _SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release_all()
        return _SUCCESS


def _refuse_invalid_transitions(node: LifecycleNode) -> None:
    """Make ``node``'s ``~/change_state`` service refuse a transition the current state does
    not have (cleanup while active) with ``success`` False, as the C++ lifecycle node does:
    rclpy's raises ``RCLError`` out of the executor, which ends the process.

    The service is found through public rclpy API (``Node.services``, ``Service.srv_type``,
    ``Service.callback``, which the executor calls per request) and its callback wrapped;
    overriding rclpy's name-mangled ``_LifecycleNodeMixin__on_change_state`` would silently
    stop working were it renamed.  Without the service (a future rclpy) the node is not
    built: RuntimeError.
    """
    services = [s for s in node.services if s.srv_type is ChangeState]
    if len(services) != 1:
        raise RuntimeError(f'{node.get_name()}: expected one lifecycle_msgs/ChangeState '
                           f'service from rclpy.lifecycle, found {len(services)}: cannot '
                           'guard ~/change_state against invalid transitions')
    service = services[0]
    change_state = service.callback

    def refusing(request, response):
        try:
            return change_state(request, response)
        except _rclpy.RCLError as exc:
            node.get_logger().warning(f'transition refused: {exc}')
            response.success = False
            return response

    refusing.refuses_invalid_transitions = True
    service.callback = refusing


def declared_parameters(node_module: ModuleType) -> Optional[tuple[Spec, ...]]:
    """The parameters the node of ``node_module`` declares from specs.

    Parameters
    ----------
    node_module : module
        A module of ``sdc_guidance.nodes`` with a node class and its ``PARAMETERS``.

    Returns
    -------
    tuple of Spec, or None
        ``PARAMETERS``, plus :data:`AUTOSTART` when the module's node is a
        :class:`ManagedNode` (which declares it); None without ``PARAMETERS``.  rclpy's own
        ``use_sim_time`` is not among them.

    See Also
    --------
    sdc_guidance.app.overrides.node_parameters, sdc_guidance.app.parameter_docs.node_parameters
    """
    specs = getattr(node_module, 'PARAMETERS', None)
    if specs is None:
        return None
    return tuple(specs) + ((AUTOSTART,) if is_lifecycle_module(node_module) else ())


def is_lifecycle_module(node_module: ModuleType) -> bool:
    """Whether ``node_module`` defines a :class:`ManagedNode` (a lifecycle node)."""
    return any(isinstance(obj, type) and issubclass(obj, ManagedNode) and obj is not ManagedNode
               and obj.__module__ == node_module.__name__ for obj in vars(node_module).values())
