"""What the recorder's bounded-loss flush costs, and what it bounds.

Runs the recorder node (its own process) against an in-process publisher of /odom
(nav_msgs/Odometry) and /cmd_vel (geometry_msgs/TwistStamped) at ``--rate`` Hz each, with the
default ``flush_interval`` and with ``flush_interval:=0`` (no periodic flush: chunks reach the
file only when 64 KiB are full), alternating within each round so both see the same load:

* recorder CPU seconds while recording (``/proc/<pid>/stat`` user + system, start-up
  excluded) and bag size after a clean stop; the ratio default / no periodic flush;
* SIGKILL loss: the recorder is killed after ``--kill-after`` s, the bag repaired
  (``repair_bag``), and the loss is the kill time minus the log time of the last message
  kept (wall clock).  Fails if the default's worst loss exceeds 1 s (docs/bags.md).

    python bench/recorder_flush.py --rounds 3 --kills 3
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

from tqdm import tqdm

from _report import finish, host

LOSS_BOUND_S = 1.0


def _cpu_seconds(pid: int) -> float:
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class _Publisher:
    """In-process publishers of the two streams, 1000-deep reliable volatile.

    Each run gets topics of its own (``/<run>/odom`` ...): a SIGKILLed recorder's readers stay
    matched until their liveliness lease runs out, never acknowledge, and would slow a
    reliable writer the next recorder shares with them.
    """

    def __init__(self) -> None:
        import rclpy
        from geometry_msgs.msg import TwistStamped
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        rclpy.init()
        self.rclpy = rclpy
        self.node = rclpy.create_node('flush_bench_publisher')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.types = Odometry, TwistStamped
        self.qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.odom = self.cmd = None
        self.msgs = Odometry(), TwistStamped()

    def topics(self, run: str) -> tuple[str, str]:
        """Publish on the topics of ``run`` from now on; returns their names."""
        for pub in (self.odom, self.cmd):
            if pub is not None:
                self.node.destroy_publisher(pub)
        names = f'/{run}/odom', f'/{run}/cmd_vel'
        self.odom, self.cmd = (self.node.create_publisher(t, n, self.qos)
                               for t, n in zip(self.types, names))
        return names

    def wait_matched(self, proc: subprocess.Popen, name: str, timeout: float = 30.0) -> None:
        """Wait for recorder ``name``'s latched ``~/ready`` (every publisher matched).

        Not the publishers' subscription counts: a SIGKILLed recorder's subscriptions stay
        matched until their liveliness lease runs out, so they would count for the next one.
        """
        from std_msgs.msg import Bool

        from sdc_guidance.nodes.messages import ready_signal_qos
        from sdc_guidance.nodes.spin import spin_until

        ready = []
        sub = self.node.create_subscription(Bool, f'/{name}/ready', ready.append,
                                            ready_signal_qos())
        try:
            if not spin_until(self.executor, lambda: ready or proc.poll() is not None, timeout,
                              poll=0.05) or not ready:
                raise RuntimeError(f'recorder {name} did not match the publishers')
        finally:
            self.node.destroy_subscription(sub)

    def publish_for(self, seconds: float, rate: float) -> None:
        odom, cmd = self.msgs
        start = time.monotonic()
        k = 0
        while time.monotonic() - start < seconds:
            odom.pose.pose.position.x = float(k)
            cmd.twist.angular.z = 0.001 * k
            self.odom.publish(odom)
            self.cmd.publish(cmd)
            k += 1
            time.sleep(max(0.0, start + k / rate - time.monotonic()))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def _start_recorder(pub: _Publisher, bag: Path, flush_interval: float) -> subprocess.Popen:
    topics = ', '.join(pub.topics(bag.name))
    return subprocess.Popen(
        [sys.executable, '-m', 'sdc_guidance.nodes.recorder', '--ros-args',
         '-r', f'__node:=recorder_{bag.name}', '-p',
         f'output:={bag}', '-p', f'topics:=[{topics}]', '-p',
         f'flush_interval:={flush_interval}'],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _cost(pub: _Publisher, root: Path, name: str, flush_interval: float, seconds: float,
          rate: float) -> tuple[float, int]:
    bag = root / name
    proc = _start_recorder(pub, bag, flush_interval)
    pub.wait_matched(proc, f'recorder_{name}')
    cpu0 = _cpu_seconds(proc.pid)
    pub.publish_for(seconds, rate)
    cpu = _cpu_seconds(proc.pid) - cpu0
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=30)
    return cpu, sum(p.stat().st_size for p in bag.glob('*.mcap'))


def _loss(pub: _Publisher, root: Path, name: str, flush_interval: float, kill_after: float,
          rate: float) -> float:
    from sdc_guidance.bag.reader import TruncatedBagWarning, read_raw_messages
    from sdc_guidance.bag.repair import repair_bag

    bag = root / name
    proc = _start_recorder(pub, bag, flush_interval)
    pub.wait_matched(proc, f'recorder_{name}')
    pub.publish_for(kill_after, rate)
    killed_at = time.time_ns()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    repair_bag(bag, keep_original=False)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', TruncatedBagWarning)
        last = max((m.log_time_ns for m in read_raw_messages(bag)), default=None)
    return (killed_at - last) / 1e9 if last is not None else kill_after


def main(argv=None) -> int:
    from sdc_guidance.bag.writer import DEFAULT_FLUSH_INTERVAL_S

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rounds', type=int, default=3, help='cost runs per setting')
    parser.add_argument('--seconds', type=float, default=10.0, help='recording per cost run')
    parser.add_argument('--rate', type=float, default=100.0, help='Hz per topic')
    parser.add_argument('--kills', type=int, default=3, help='SIGKILL runs per setting')
    parser.add_argument('--kill-after', type=float, default=3.0)
    parser.add_argument('--json', default='bench/results/recorder_flush.json')
    parser.add_argument('--plot', default='bench/results/recorder_flush.png')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    settings = {'default': DEFAULT_FLUSH_INTERVAL_S, 'no_periodic_flush': 0.0}
    cost = {name: {'cpu_s': [], 'bytes': []} for name in settings}
    loss = {name: [] for name in settings}
    pub = _Publisher()
    try:
        with tempfile.TemporaryDirectory(prefix='flush-bench-') as tmp:
            root = Path(tmp)
            jobs = [('cost', r, n) for r in range(args.rounds) for n in settings] + \
                   [('loss', r, n) for r in range(args.kills) for n in settings]
            for kind, r, name in tqdm(jobs, desc='recorder runs', unit='run'):
                if kind == 'cost':
                    cpu, size = _cost(pub, root, f'cost_{name}_{r}', settings[name],
                                      args.seconds, args.rate)
                    cost[name]['cpu_s'].append(cpu)
                    cost[name]['bytes'].append(size)
                else:
                    loss[name].append(_loss(pub, root, f'loss_{name}_{r}', settings[name],
                                            args.kill_after, args.rate))
    finally:
        pub.close()
    mean = {name: {k: sum(v) / len(v) for k, v in c.items()} for name, c in cost.items()}
    d, n = mean['default'], mean['no_periodic_flush']
    record = {
        'host': host(), 'settings': settings, 'rate_hz_per_topic': args.rate,
        'seconds': args.seconds, 'cost': cost, 'loss_s': loss,
        'cpu_ratio': d['cpu_s'] / n['cpu_s'], 'size_ratio': d['bytes'] / n['bytes'],
    }
    print(f"recorder CPU while recording {args.seconds:g} s of 2 x {args.rate:g} Hz: default "
          f"(flush_interval {DEFAULT_FLUSH_INTERVAL_S:g} s) {d['cpu_s']:.3f} s, no periodic "
          f"flush {n['cpu_s']:.3f} s, ratio {record['cpu_ratio']:.3f}")
    print(f"bag size: default {d['bytes'] / 1e3:.1f} kB, no periodic flush "
          f"{n['bytes'] / 1e3:.1f} kB, ratio {record['size_ratio']:.4f}")
    for name in settings:
        print(f'SIGKILL loss ({name}): max {max(loss[name]):.3f} s, '
              f'mean {sum(loss[name]) / len(loss[name]):.3f} s over {len(loss[name])} kills')
    _plot(record, args.plot)
    failures = [] if max(loss['default']) <= LOSS_BOUND_S else [
        f"default flush lost {max(loss['default']):.3f} s > {LOSS_BOUND_S} s"]
    return finish(record, failures, args.json)


def _plot(record: dict, path: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    names = list(record['settings'])
    fig, (ax_loss, ax_cpu) = plt.subplots(1, 2, figsize=(9, 3.5))
    for k, name in enumerate(names):
        ax_loss.plot([k] * len(record['loss_s'][name]), record['loss_s'][name], 'o')
        ax_cpu.plot([k] * len(record['cost'][name]['cpu_s']), record['cost'][name]['cpu_s'], 'o')
    ax_loss.axhline(LOSS_BOUND_S, color='r', ls='--', label='documented bound')
    for ax, label in ((ax_loss, 'lost at SIGKILL [s]'), (ax_cpu, 'recorder CPU [s]')):
        ax.set_xticks(range(len(names)), names)
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)
    ax_loss.legend(loc='best')
    fig.suptitle(f"recorder flush: CPU ratio {record['cpu_ratio']:.2f}, "
                 f"size ratio {record['size_ratio']:.3f}")
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    print(f'wrote {path}')


if __name__ == '__main__':
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
