"""SIGINT and SIGTERM stop every node promptly with its shutdown report, under load.

All nine nodes run at once, as processes, while this process floods ``odom`` at 1 kHz (the
tracker, wind_guidance and formation_agent answer it) and ``state`` at 100 Hz; then each gets
the signal and must exit within :data:`EXIT_BUDGET_S` with code 0, its report printed, and
leave the graph a peer (the flooding participant) sees within :data:`LEAVE_BUDGET_S`.  With
discovery on localhost rmw_fastrtps uses shared memory and UDP whatever
``FASTDDS_BUILTIN_TRANSPORTS`` says, so this is the shared-memory case (docs/shutdown.md).
The slow variant repeats the round eight times.  Half the nodes get SIGINT, half SIGTERM.
"""
from __future__ import annotations

import os
import signal
import subprocess
import threading
import time

import pytest
import rclpy
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from ros_helpers import spin_until
from sdc_guidance.app.launcher import ProcessGroup, ros_args
from sdc_guidance.nodes.messages import contract_qos, make_odometry
from sdc_guidance.nodes.process import STOP_DEADLINE_S

pytestmark = pytest.mark.timing   # pytest.ini: a session of their own, one at a time

#: The issue's bound, and the life cycle's own deadline (a process still there then exits 1).
EXIT_BUDGET_S = STOP_DEADLINE_S
#: Seconds from the last exit until no node is on the peer's graph.  A destroyed participant
#: says so at once (0.00 s measured under load); one killed alive leaves only when its lease
#: (Fast DDS's default, 20 s) runs out.
LEAVE_BUDGET_S = 2.0
SETTLE_S = 1.0          # flood time once every node is on the graph, before the signal

#: label -> (node, parameters, namespace); the node name on the graph is the node
NODES = {
    'tracker': ('tracker', {}, ''),
    'wind_guidance': ('wind_guidance', {'law': 'gpp'}, ''),
    'formation_agent': ('formation_agent', {'mode': 'reference', 'neighbours': ['other'],
                                            'nominal_distances': [5.0]}, ''),
    'self_trigger': ('self_trigger', {}, ''),
    'simulator': ('simulator', {'required_subscribers': ['odom=9']}, 'sim'),
    'sampled_plant': ('sampled_plant', {}, 'plant'),
    'team_simulator': ('team_simulator', {'agents': 2}, 'team'),
    'recorder': ('recorder', {'topics': ['odom', 'state']}, ''),      # + output (per round)
    'replay': ('replay', {'loop': True}, 'replay'),                   # + bag (per round)
}

#: The lifecycle (commanding) nodes, which log "active: commanding" once built.
MANAGED = ('tracker', 'wind_guidance', 'formation_agent', 'self_trigger')


class Flood:
    """Publishes odom at 1 kHz, an observation at 20 Hz and state at 100 Hz from a thread."""

    def __init__(self, namespace: str):
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.namespace = namespace
        self.node = rclpy.create_node('shutdown_flood', namespace=namespace,
                                      context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.odom = self.node.create_publisher(Odometry, 'odom', contract_qos())
        self.obs = self.node.create_publisher(PointStamped, 'target/observation', contract_qos())
        self.state = self.node.create_publisher(JointState, 'state', contract_qos())
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        k, start = 0, time.perf_counter()
        while not self.stop.is_set():
            stamp = self.node.get_clock().now().to_msg()
            self.odom.publish(make_odometry(stamp, 'map', 'base_link', -60.0, 5.0, 1.2, 10.0, 0.0))
            if k % 50 == 0:
                p = PointStamped()
                p.header.stamp, p.header.frame_id = stamp, 'map'
                self.obs.publish(p)
            if k % 10 == 0:
                s = JointState()
                s.header.stamp = stamp
                s.position = [1.0, 2.0]
                self.state.publish(s)
            k += 1
            pause = start + k * 1e-3 - time.perf_counter()
            if pause > 0:
                time.sleep(pause)

    def names(self) -> set[tuple[str, str]]:
        """(namespace, name) of the nodes of this round: other sessions on the machine may
        share the domain and run nodes of the same names."""
        return {(ns, name) for name, ns in self.node.get_node_names_and_namespaces()
                if ns == self.namespace or ns.startswith(self.namespace + '/')}

    def close(self):
        self.stop.set()
        self.thread.join()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _odometry_bag(path) -> str:
    """A 10-s bag of odometry at 10 Hz, for the replay node to loop."""
    from rclpy.serialization import serialize_message

    from sdc_guidance.bag import McapBagWriter

    with McapBagWriter(str(path)) as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        for k in range(100):
            stamp = rclpy.time.Time(nanoseconds=k * 100_000_000).to_msg()
            msg = make_odometry(stamp, 'map', 'base_link', 0.0, 0.0, 0.0, 10.0, 0.0)
            writer.write('/odom', serialize_message(msg), k * 100_000_000)
    return str(path)


def _round(tmp_path, env, k: int) -> dict:
    """Start every node, flood, signal them all (SIGINT and SIGTERM alternately, shifted by
    ``k``); returns label -> (signal, exit code, seconds, log)."""
    root = f'/shutdown_{os.getpid()}_{k}'   # this round's nodes, whoever shares the domain
    flood = Flood(root)
    group = ProcessGroup(str(tmp_path / f'logs{k}'), env)
    files = {'recorder': {'output': str(tmp_path / f'bag{k}')},
             'replay': {'bag': _odometry_bag(tmp_path / f'played{k}')}}
    results = {}
    try:
        procs = {label: group.start(node, ros_args({'use_sim_time': False, **params,
                                                    **files.get(label, {})},
                                                   namespace=f'{root}/{ns}'.rstrip('/')),
                                    name=label)
                 for label, (node, params, ns) in NODES.items()}
        wanted = {(f'{root}/{ns}'.rstrip('/'), node) for node, _, ns in NODES.values()}
        assert spin_until(flood.executor, lambda: wanted <= flood.names()
                          or any(p.poll() is not None for p in procs.values()), timeout=60.0), \
            f'not on the graph: {wanted - flood.names()}'
        # on the graph is not built yet: a node still loading its table or compiling is
        # stopped during start-up, without its report (the last test's case)
        logs = {label: tmp_path / f'logs{k}' / f'{label}.log' for label in MANAGED}
        assert spin_until(flood.executor, lambda: all(
            path.exists() and 'active: commanding' in path.read_text()
            for path in logs.values()) or any(p.poll() is not None for p in procs.values()),
            timeout=60.0), 'not active: ' + ', '.join(
                label for label, path in logs.items()
                if not path.exists() or 'active: commanding' not in path.read_text())
        spin_until(flood.executor, lambda: False, timeout=SETTLE_S)
        assert all(p.poll() is None for p in procs.values()), \
            {label: p.returncode for label, p in procs.items()}
        sent, signals, ended = {}, {}, {}

        def wait(label, proc):          # one waiter per process: each exit timed as it comes
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            ended[label] = time.monotonic()

        waiters = []
        for i, (label, proc) in enumerate(procs.items()):
            signals[label] = (signal.SIGINT, signal.SIGTERM)[(i + k) % 2]
            proc.send_signal(signals[label])
            sent[label] = time.monotonic()
            waiters.append(threading.Thread(target=wait, args=(label, proc)))
            waiters[-1].start()
        for waiter in waiters:
            waiter.join()
        for label, proc in procs.items():
            results[label] = [signals[label], proc.returncode, ended[label] - sent[label]]
        exited = time.monotonic()
        spin_until(flood.executor, lambda: not wanted & flood.names(),
                   timeout=LEAVE_BUDGET_S + 1.0)
        leave = time.monotonic() - exited
        still = wanted & flood.names()
    finally:
        group.stop(grace=1.0)
        flood.close()
    for label in results:
        results[label].append((tmp_path / f'logs{k}' / f'{label}.log').read_text())
    results['graph'] = (leave, still)
    return results


def _check(results: dict) -> None:
    """Every node exited 0 within :data:`EXIT_BUDGET_S` with its report, and left the graph."""
    leave, still = results.pop('graph')
    print(', '.join(f'{label} {r[0].name} {r[1]} {r[2]:.2f} s' for label, r in results.items())
          + f'; graph left {leave:.2f} s after the last exit'
          + (f', still there: {still}' if still else ''))
    for label, (sig, code, seconds, log) in results.items():
        node = NODES[label][0]
        assert code == 0, f'{label} after {sig.name}: exit {code}\n{log}'
        assert seconds <= EXIT_BUDGET_S, f'{label} took {seconds:.2f} s after {sig.name}\n{log}'
        assert any(line.startswith(f'[{node}] ') and 'stopped during start-up' not in line
                   for line in log.splitlines()), f'{label}: no shutdown report\n{log}'
    assert not still and leave <= LEAVE_BUDGET_S, f'{still} on the graph {leave:.2f} s after'


def test_every_node_stops_promptly_with_its_report_under_load(tmp_path, ros_domain_env):
    _check(_round(tmp_path, ros_domain_env, 0))


@pytest.mark.slow
def test_every_node_stops_promptly_with_its_report_under_load_repeatedly(tmp_path,
                                                                         ros_domain_env):
    for k in range(8):     # each node gets SIGINT four times and SIGTERM four times
        _check(_round(tmp_path, ros_domain_env, k))


def test_a_signal_during_start_up_stops_the_node_cleanly(tmp_path, ros_domain_env):
    """A signal while the node is being built (here: solving a built-in table, in an empty
    store) ends start-up at once, saying so, with exit code 0 and no traceback."""
    env = {**ros_domain_env, 'SDC_GUIDANCE_TABLE_STORE': str(tmp_path / 'empty_store')}
    group = ProcessGroup(str(tmp_path / 'logs'), env)
    with group:
        proc = group.start('tracker',
                           ros_args({'policy_table': 'builtin:observation_loss_0.01_0.1'}))
        log = tmp_path / 'logs' / 'tracker.log'
        # the built-in loss table is solved on first use (a minute), inside the constructor
        assert spin_until_text(log, 'solving built-in table', proc), log.read_text()
        proc.send_signal(signal.SIGINT)
        start = time.monotonic()
        proc.wait(timeout=10.0)
        seconds = time.monotonic() - start
    text = log.read_text()
    assert proc.returncode == 0, text
    assert seconds <= EXIT_BUDGET_S, f'{seconds:.2f} s\n{text}'
    assert '[tracker] stopped during start-up' in text, text
    assert 'Traceback' not in text, text


#: sitecustomize for a recorder process whose stop hangs once its bag is closed
_STUCK_AFTER_CLOSE = """
import importlib.abc, importlib.machinery, sys, time

class _Stick(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name != 'sdc_guidance.nodes.recorder':
            return None
        sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        load = spec.loader.exec_module

        def exec_module(module):
            load(module)
            module.Recorder.destroy_node = lambda node: time.sleep(60)
        spec.loader.exec_module = exec_module
        return spec

sys.meta_path.insert(0, _Stick())
"""


def test_a_recorder_stuck_after_closing_its_bag_ends_with_its_stack(tmp_path, ros_domain_env):
    """Once its bag is closed the recorder cannot lose data; stuck after that (seen once in
    CI: killed 10 s after SIGTERM, no stack) it ends by the life cycle's deadline, exit 1,
    every thread's stack in its log, the bag complete.  The stand-in hang: destroy_node
    sleeps 60 s."""
    from sdc_guidance.bag.repair import bag_needs_repair

    (tmp_path / 'site').mkdir()
    (tmp_path / 'site' / 'sitecustomize.py').write_text(_STUCK_AFTER_CLOSE)
    path = os.pathsep.join(p for p in (str(tmp_path / 'site'), ros_domain_env.get('PYTHONPATH'))
                           if p)
    group = ProcessGroup(str(tmp_path / 'logs'), {**ros_domain_env, 'PYTHONPATH': path})
    bag = tmp_path / 'bag'
    with group:
        proc = group.start('recorder', ros_args({'output': str(bag), 'topics': ['/odom']},
                                                namespace=f'/stuck_{os.getpid()}'))
        log = tmp_path / 'logs' / 'recorder.log'
        assert spin_until_text(log, 'recorder ready', proc), log.read_text()
        proc.send_signal(signal.SIGTERM)
        start = time.monotonic()
        proc.wait(timeout=STOP_DEADLINE_S + 10.0)
        seconds = time.monotonic() - start
    text = log.read_text()
    assert proc.returncode == 1, text
    assert STOP_DEADLINE_S <= seconds <= STOP_DEADLINE_S + 1.0, f'{seconds:.2f} s'
    assert 'recorded 0 messages' in text and 'Timeout (0:00:02)!' in text, text
    assert 'sitecustomize.py' in text, text            # the stack names the stuck call
    assert not bag_needs_repair(str(bag)), 'the bag was left unclosed'


def spin_until_text(path, text: str, proc, timeout: float = 60.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if path.exists() and text in path.read_text():
            return True
        time.sleep(0.01)
    return False


def test_a_destroyed_lifecycle_node_leaves_the_graph(ros_context):
    """rclpy's LifecycleNode.destroy_node leaves the lifecycle state machine holding the node,
    so the node (and its DDS participant) lived on until the process ended, and ended then
    killed; ManagedNode.destroy_node also destroys the state machine."""
    from sdc_guidance.nodes.tracker import TrackerNode

    context = rclpy.context.Context()
    rclpy.init(context=context)
    try:
        tracker = TrackerNode(context=context)
        observer = rclpy.create_node('shutdown_observer', context=ros_context)
        executor = SingleThreadedExecutor(context=ros_context)
        executor.add_node(observer)

        def on_graph() -> bool:
            return any(name == 'tracker' for name, _ in observer.get_node_names_and_namespaces())

        assert spin_until(executor, on_graph, timeout=20.0)
        tracker.destroy_node()
        # a destroyed participant says so at once (its lease would take 20 s)
        assert spin_until(executor, lambda: not on_graph(), timeout=2.0), \
            'tracker still on the graph 2 s after destroy_node'
        executor.shutdown()
        observer.destroy_node()
    finally:
        rclpy.shutdown(context=context)
