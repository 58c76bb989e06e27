"""The topic contract every sdc_guidance node follows (relative names, SI units, REP 103).

Imported by nodes, the demo runner and launch files, so it stays dependency-free.
"""

ODOM = 'odom'                               # nav_msgs/Odometry
CMD_VEL = 'cmd_vel'                         # geometry_msgs/TwistStamped (or Twist)
OBSERVATION = 'target/observation'          # geometry_msgs/PointStamped, only when seen
GROUND_TRUTH = 'target/ground_truth'        # geometry_msgs/PointStamped, simulator only
CLOCK = '/clock'                            # rosgraph_msgs/Clock, simulator only
DIAGNOSTICS = '/diagnostics'                # diagnostic_msgs/DiagnosticArray
RECORDER_READY = 'recorder/ready'           # std_msgs/Bool, latched: recorder matched all
TRACKER_READY = 'tracker/ready'             # std_msgs/Bool, latched: tracker hears its inputs

#: What a tracking run records.
TRACKING_TOPICS = [CLOCK, ODOM, CMD_VEL, OBSERVATION, GROUND_TRUTH, DIAGNOSTICS]

#: Simulator parameters for a loss-free recorded run: start only once the tracker and the
#: recorder hear every stream -- matched on the simulator's side (required_subscribers) and on
#: theirs (the latched ready signals: DDS matching is not symmetric, and an observation that
#: reaches the tracker only after the first odometry would change the first command) -- and
#: take cmd_vel transient-local so a command sent before matching completed still arrives.
RECORDED_RUN_SIMULATOR = {
    'required_subscribers': [f'{CLOCK}=2', f'{ODOM}=2', f'{OBSERVATION}=2',
                             f'{GROUND_TRUTH}=1', f'{CMD_VEL}=2'],
    'start_triggers': [RECORDER_READY, TRACKER_READY],
    'transient_local': True,
}
#: Tracker parameters for the same run.
RECORDED_RUN_TRACKER = {'transient_local': True}
