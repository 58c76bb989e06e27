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

#: Input QoS of every node in a lockstep run through our own simulators: reliable, so no
#: sample is lost and the run equals its off-line twin (a node's default, 'auto', is best
#: effort, which matches the sensor-data publishers of other stacks; sdc_guidance.nodes.qos).
#: A composed recorded run (sdc_guidance.nodes.composition: the demos, rerun) needs nothing
#: else: in one process matching is immediate and delivery synchronous.  The RECORDED_*
#: settings below are for recorded runs whose nodes are separate processes (ros2 launch).
LOCKSTEP_QOS = {'qos': 'reliable'}

# self-triggered sampling (ch. 7): the self_trigger node and the sampled_plant simulator
STATE = 'state'                             # sensor_msgs/JointState: position = sampled state
CONTROL = 'control'                         # sensor_msgs/JointState: effort = held input
SAMPLE_REQUEST = 'sample_request'           # std_msgs/Empty: "sample now"
NEXT_UPDATE = '~/next_update'               # builtin_interfaces/Time: scheduled next sample
SELF_TRIGGER_READY = 'self_trigger/ready'   # std_msgs/Bool, latched: self_trigger hears state

#: What a self-triggered run records, with types (some are not on the graph when the
#: recorder starts, and none has a conventional type).
SELF_TRIGGER_TOPICS = [CLOCK, f'{STATE}:sensor_msgs/msg/JointState',
                       f'{CONTROL}:sensor_msgs/msg/JointState',
                       f'{SAMPLE_REQUEST}:std_msgs/msg/Empty',
                       'self_trigger/next_update:builtin_interfaces/msg/Time', DIAGNOSTICS]
#: sampled_plant parameters for a loss-free recorded run (see RECORDED_RUN_SIMULATOR).
RECORDED_SELF_TRIGGER_PLANT = {
    'required_subscribers': [f'{CLOCK}=2', f'{STATE}=2'],
    'start_triggers': [RECORDER_READY, SELF_TRIGGER_READY],
    'transient_local': True,
    **LOCKSTEP_QOS,
}
#: self_trigger parameters for the same run.
RECORDED_SELF_TRIGGER = {'transient_local': True, **LOCKSTEP_QOS}

# wind guidance (ch. 5): the wind_guidance node and the simulator's wind scenario
GOAL = 'goal'                               # geometry_msgs/PointStamped, latched
WIND = 'wind'                               # geometry_msgs/Vector3Stamped: wind velocity, m/s
WIND_GUIDANCE_READY = 'wind_guidance/ready'  # std_msgs/Bool, latched: it hears its inputs

#: What a wind run records (goal and wind have no conventional type, so it is given).
WIND_TOPICS = [CLOCK, ODOM, CMD_VEL, f'{GOAL}:geometry_msgs/msg/PointStamped',
               f'{WIND}:geometry_msgs/msg/Vector3Stamped',
               'wind_guidance/markers:visualization_msgs/msg/MarkerArray', DIAGNOSTICS]

#: What a tracking run records.
TRACKING_TOPICS = [CLOCK, ODOM, CMD_VEL, OBSERVATION, GROUND_TRUTH, DIAGNOSTICS,
                   'tracker/markers:visualization_msgs/msg/MarkerArray']
#: The message type of target/observation for each ``observation_type`` of simulator and
#: tracker: a recorder composed with them must subscribe the same one (one participant
#: refuses two types on one topic).
OBSERVATION_MSG_TYPES = {'point': 'geometry_msgs/msg/PointStamped',
                         'pose': 'geometry_msgs/msg/PoseStamped',
                         'pose_array': 'geometry_msgs/msg/PoseArray'}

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
    'observation_type': 'pose_array',
    **LOCKSTEP_QOS,
}
#: Tracker parameters for the same run: the observation of a step may arrive after its odometry
#: (DDS orders per topic), so the simulator reports at every step (a PoseArray, empty = not
#: seen) and the tracker answers each odometry with the report of its stamp (pairing by stamp).
RECORDED_RUN_TRACKER = {'transient_local': True, 'observation_type': 'pose_array',
                        'pair_observations': True, **LOCKSTEP_QOS}

# formation control (ch. 6): formation_agent nodes in namespaces agent<i>, one team_simulator
FORMATION_AGENT_READY = 'formation_agent/ready'  # std_msgs/Bool, latched: it hears every odom
PREDICTED_PATH = 'predicted_path'                 # visualization_msgs/MarkerArray, per agent


#: formation_agent parameters for a recorded formation run.
RECORDED_FORMATION_AGENT = {'transient_local': True, **LOCKSTEP_QOS}
#: formation_agent parameters for any lockstep run, composed or not: a neighbour's odometry of
#: a step may be served after the own, so the agent answers its own odometry once every
#: neighbour's of the same stamp has come (pairing by stamp).  The node's default, false,
#: answers at once with the latest states, as a robot on wall time needs (its neighbours
#: never publish its own stamp).
LOCKSTEP_FORMATION_AGENT = {'pair_neighbours': True}


def absolute_topic(name, namespace=''):
    """The fully qualified name of a topic: ``name`` if it is absolute, else ``name`` in
    ``namespace`` (``''`` = the root), as ROS resolves a node's relative topic.

    ``absolute_topic('odom')`` is ``'/odom'``, ``absolute_topic('odom', 'agent0')``
    ``'/agent0/odom'``, ``absolute_topic('/clock', 'agent0')`` ``'/clock'``.  A node's fully
    qualified name is made the same way (``absolute_topic('formation_agent', 'agent0')``).
    """
    if name.startswith('/'):
        return name
    ns = namespace.strip('/')
    return f'/{ns}/{name}' if ns else f'/{name}'


def formation_topics(names, predicted_path=False):
    """What a formation run records: /clock, /diagnostics and every agent's odom and cmd_vel
    (and its predicted_path markers, typed: they need not be on the graph yet).

    Parameters
    ----------
    names : sequence of str
        Agent namespaces, e.g. ``['agent0', …, 'agent4']``.
    predicted_path : bool
        Also record ``/<name>/predicted_path``.
    """
    per_agent = [ODOM, CMD_VEL] + (
        [f'{PREDICTED_PATH}:visualization_msgs/msg/MarkerArray'] if predicted_path else [])
    return [CLOCK, DIAGNOSTICS] + [f'/{n}/{t}' for n in names for t in per_agent]


def recorded_formation_simulator(agents):
    """team_simulator parameters for a loss-free recorded formation run of ``agents`` agents.

    As RECORDED_RUN_SIMULATOR: start only once every odom is matched with the agent, its
    N − 1 neighbours and the recorder (N + 1 subscribers), and the recorder's latched ready
    says it is matched with every publisher; the agents' formation_agent/ready the team
    simulator always waits for.  cmd_vel transient-local, as the agents publish it
    (RECORDED_FORMATION_AGENT).
    """
    return {'odom_subscribers': int(agents) + 1, 'start_triggers': [RECORDER_READY],
            'transient_local': True, **LOCKSTEP_QOS}
