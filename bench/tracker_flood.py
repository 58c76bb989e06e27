"""Real time means the newest odometry: a tracker process under a 1-kHz odometry flood.

A publisher in this process sends ``odom`` (reliable, depth 200, as our simulator does) at
``--rate`` Hz for ``--duration`` s with wall-clock stamps, and an observation at 20 Hz; a
subscriber takes every ``cmd_vel``.  The latency of a command is its arrival time minus the
send time of the odometry whose stamp it carries; odometry never answered counts as such.
The tracker process's resident memory is sampled once a second.

Two trackers are measured one after the other in the same run:

* ``newest`` -- the tracker as shipped (``qos: auto``: best effort, keep the newest odometry);
* ``queue``  -- the old behaviour, baseline: reliable inputs kept 200 deep, so under load the
  tracker works through a queue of old odometry (the module constants patched in that
  process only).

Usage: ``python bench/tracker_flood.py [--duration 10] [--rate 1000] [--json out.json]
[--plot out.png]``.
Exits non-zero if the newest tracker's p99 exceeds 50 ms or its memory grew by > 20 MB.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _report import finish, host  # noqa: E402

P99_BUDGET_MS = 50.0
MEMORY_GROWTH_BUDGET_MB = 20.0

#: How each tracker is started: the shipped node, or with the old 200-deep reliable inputs.
TRACKERS = {
    'newest': 'from sdc_guidance.nodes.tracker import main; main()',
    'queue': ('import sdc_guidance.nodes.qos as q; q.NEWEST_DEPTH = q.INPUT_DEPTH = 200; '
              'from sdc_guidance.nodes.tracker import main; main()'),
}


def _rss_mb(pid: int) -> float:
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024
    return float('nan')


def flood(kind: str, duration: float, rate: float, env: dict, log_dir: str,
          namespace: str = 'flood') -> dict:
    """Flood one tracker process (``kind`` in :data:`TRACKERS`) and measure it.

    Returns
    -------
    dict
        ``sent``, ``answered`` (fraction), ``p50_ms``/``p99_ms``/``max_ms`` of the
        odometry-to-command latency, ``rss_start_mb``/``rss_end_mb``/``rss_max_mb``.
    """
    import rclpy
    from geometry_msgs.msg import PointStamped, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from sdc_guidance.nodes.messages import contract_qos, make_odometry
    from sdc_guidance.nodes.spin import spin_until

    code = TRACKERS[kind]
    log = open(os.path.join(log_dir, f'tracker_{kind}.log'), 'w')
    proc = subprocess.Popen(
        [sys.executable, '-u', '-c', code, '--ros-args', '-r', f'__ns:=/{namespace}']
        + (['-p', 'qos:=reliable'] if kind == 'queue' else []),
        stdout=log, stderr=subprocess.STDOUT, env=env)
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('flood', namespace=namespace, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    odom = node.create_publisher(Odometry, 'odom', contract_qos())
    obs = node.create_publisher(PointStamped, 'target/observation', contract_qos())
    sent, received = {}, {}

    def on_command(msg):
        received.setdefault(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                            time.perf_counter())
    sub = node.create_subscription(TwistStamped, 'cmd_vel', on_command,
                                   QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    rss = []
    try:
        def matched():
            return bool(odom.get_subscription_count() and obs.get_subscription_count()
                        and sub.get_publisher_count())

        if not spin_until(executor, lambda: matched() or proc.poll() is not None, 60.0,
                          poll=0.05) or not matched():
            raise RuntimeError(f'tracker {kind} did not match; see {log.name}')
        stop = threading.Event()

        def publish():
            clock = node.get_clock()
            period, k = 1.0 / rate, 0
            start = time.perf_counter()
            target = PointStamped()
            target.header.frame_id = 'map'
            while not stop.is_set():
                now = clock.now()
                stamp = now.to_msg()
                if k % max(1, int(rate / 20)) == 0:     # the target at 20 Hz
                    target.header.stamp = stamp
                    obs.publish(target)
                msg = make_odometry(stamp, 'map', 'base_link', -60.0 + 1e-4 * k, 5.0, 1.2,
                                    10.0, 0.0)
                sent[now.nanoseconds] = time.perf_counter()
                odom.publish(msg)
                k += 1
                pause = start + k * period - time.perf_counter()
                if pause > 0:
                    time.sleep(pause)
        sampler_next = time.monotonic()
        thread = threading.Thread(target=publish, daemon=True)
        thread.start()
        end = time.monotonic() + duration
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
            if time.monotonic() >= sampler_next:
                rss.append(_rss_mb(proc.pid))
                sampler_next += 1.0
        stop.set()
        thread.join()
        rss.append(_rss_mb(proc.pid))
        spin_until(executor, None, 1.0, poll=0.01)     # the last answers in flight
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        proc.send_signal(2)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()
    latency = np.array([received[s] - sent[s] for s in sent if s in received]) * 1e3
    return {'sent': len(sent), 'answered': len(latency) / max(1, len(sent)),
            'p50_ms': float(np.percentile(latency, 50)) if latency.size else float('nan'),
            'p99_ms': float(np.percentile(latency, 99)) if latency.size else float('nan'),
            'max_ms': float(latency.max()) if latency.size else float('nan'),
            'rss_start_mb': rss[0], 'rss_end_mb': rss[-1], 'rss_max_mb': max(rss),
            'latency_ms': latency, 'rss_mb': rss}


def plot(record: dict, path: str) -> None:
    """Latency distribution (CDF) of both trackers and their memory over the flood."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from sdc_guidance.nodes.qos import NEWEST_DEPTH
    fig, (ax, mem) = plt.subplots(1, 2, figsize=(10, 4))
    for kind, label in (('newest', f'newest (qos auto, depth {NEWEST_DEPTH})'),
                        ('queue', 'old: reliable, 200 deep')):
        lat = np.sort(record[kind]['latency_ms'])
        if lat.size:
            ax.plot(lat, np.arange(1, lat.size + 1) / lat.size, label=label)
        mem.plot(record[kind]['rss_mb'], marker='o', label=label)
    ax.axvline(P99_BUDGET_MS, color='k', ls=':', label=f'{P99_BUDGET_MS:g} ms')
    ax.set_xscale('log')
    ax.set(xlabel='odometry to command, ms', ylabel='fraction of answered odometry',
           title=f"{record['rate_hz']:g}-Hz odometry for {record['duration_s']:g} s")
    mem.set(xlabel='s', ylabel='tracker RSS, MB', title='memory')
    ax.legend()
    mem.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=10.0, help='flood time, s')
    parser.add_argument('--rate', type=float, default=1000.0, help='odometry rate, Hz')
    parser.add_argument('--json', help='write the numbers here')
    parser.add_argument('--plot', help='write the latency distribution and memory here (png)')
    args = parser.parse_args()
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    record = {'host': host(), 'duration_s': args.duration, 'rate_hz': args.rate}
    with tempfile.TemporaryDirectory() as logs:
        for kind in ('newest', 'queue'):
            r = record[kind] = flood(kind, args.duration, args.rate, env, logs, f'flood_{kind}')
            print(f"{kind:>6}: {r['sent']} odometry sent, {100 * r['answered']:.1f} % answered, "
                  f"latency p50 {r['p50_ms']:.1f} ms, p99 {r['p99_ms']:.1f} ms, max "
                  f"{r['max_ms']:.1f} ms; tracker RSS {r['rss_start_mb']:.1f} -> "
                  f"{r['rss_end_mb']:.1f} MB (max {r['rss_max_mb']:.1f})")
    new, old = record['newest'], record['queue']
    record['p99_ratio_to_queue'] = new['p99_ms'] / old['p99_ms']
    print(f"p99: newest {new['p99_ms']:.1f} ms = {record['p99_ratio_to_queue']:.3f} x the "
          f"200-deep queue's {old['p99_ms']:.1f} ms "
          f"(load average {record['host']['load_average_1min']:.1f})")
    if args.plot:
        plot(record, args.plot)
        print(f'wrote {args.plot}')
    for kind in ('newest', 'queue'):
        del record[kind]['latency_ms']
    failures = []
    if not new['p99_ms'] <= P99_BUDGET_MS:
        failures.append(f"p99 {new['p99_ms']:.1f} ms > {P99_BUDGET_MS} ms")
    if new['rss_end_mb'] - new['rss_start_mb'] > MEMORY_GROWTH_BUDGET_MB:
        failures.append('tracker memory grew by '
                        f"{new['rss_end_mb'] - new['rss_start_mb']:.1f} MB")
    return finish(record, failures, args.json)


if __name__ == '__main__':
    sys.exit(main())
