# The formation as a ROS 2 launch file: agent processes each hosting a group of agents, the
# pilot and (optionally) plant_sim, all in the formation's namespace. Installed by colcon into
# share/agent_node/launch (agent_node/Cargo.toml, [package.metadata.ros]):
#
#   ros2 launch agent_node formation.launch.py
#   ros2 launch agent_node formation.launch.py agents_per_process:=2 realtime:=true \
#       namespace:=team1 config:=/path/formation.yaml gains:=/path/gains.yaml scenario:=sim1
#
# Arguments (`ros2 launch agent_node formation.launch.py --show-args`):
#   config              formation file [share/agent_node/config/paper_case.yaml]
#   gains               gains file [share/agent_node/config/gains_paper.yaml]
#   scenario            scenario of the formation file (pilot and plant_sim) [sim2]
#   agents              agents to start: `all`, `1..4` or `1,3` [all]
#   agents_per_process  agents hosted by one agent_node process [1]
#   namespace           the formation's namespace, every node's `-r __ns:=/NS` ['': none]
#   realtime            real-time mode instead of lockstep [false]
#   sensing             agent_node --sensing relative|poses|odometry ['': agent_node's default]
#   output              agent_node --output accel|velocity|unicycle ['': agent_node's default]
#   steering_point      pilot_node --steering-point plant|poses|odometry ['': pilot_node's default]
#   publish_clock       plant_sim publishes /clock (false in all but one formation of a domain) [true]
#   plant_sim           start plant_sim (false: real vehicles, or a simulator of your own) [true]
#   out                 plant_sim --out: directory for trajectory.csv, run.mcap, ... ['': none]
#   rt_priority         every node under SCHED_FIFO at this priority, 1-99 (--rt-priority; needs
#                       CAP_SYS_NICE or an rtprio limit) [0: the default scheduler]
#
# `sensing`, `output` and `steering_point` are passed only when set (non-empty): at their
# defaults the nodes' own defaults apply.
# Topics are relative names resolved in the node's namespace, so `namespace` moves the whole
# formation: nodes /NS/agent_<i>, topics /NS/agent_<i>/..., /NS/formation/..., frames
# NS/agent_<i>; /clock, /tf, /rosout and /diagnostics stay global. With two formations on one
# domain, give plant_sim `--publish-clock false` in all but one (plant_sim_args).
# DDS settings come from the environment as for any ros2 launch (ROS_DOMAIN_ID,
# ROS_AUTOMATIC_DISCOVERY_RANGE): unlike run_formation.sh, nothing here restricts discovery to
# loopback (with LOCALHOST and no multicast on lo, use agents_per_process so that the agent
# processes plus 2 stay within 12 participants).
# Fail-stop, as launch_scripts/run_formation.sh without --respawn: the exit of any process
# shuts the whole launch down; plant_sim exits at the end of the run (lockstep or real time).
#
# The launch description is built from `plan()`, a plain function of the argument values
# with no import of the launch packages, so tests/colcon/check_launch.py can check it here,
# where no ROS 2 launch is installed, against the executables' own --help.

import os

PACKAGE = 'agent_node'

# name, default, description
ARGUMENTS = [
    ('config', '', 'formation file (empty: share/agent_node/config/paper_case.yaml)'),
    ('gains', '', 'gains file (empty: share/agent_node/config/gains_paper.yaml)'),
    ('scenario', 'sim2', 'scenario of the formation file (pilot and plant_sim)'),
    ('agents', 'all', 'agents to start: `all`, `1..4` or `1,3`'),
    ('agents_per_process', '1', 'agents hosted by one agent_node process'),
    ('namespace', '', "the formation's namespace (empty: none)"),
    ('realtime', 'false', 'real-time mode instead of lockstep'),
    ('sensing', '', "agent_node --sensing relative|poses|odometry (empty: agent_node's default)"),
    ('output', '', "agent_node --output accel|velocity|unicycle (empty: agent_node's default)"),
    ('steering_point', '', "pilot_node --steering-point plant|poses|odometry (empty: pilot_node's default)"),
    ('publish_clock', 'true', 'plant_sim publishes /clock (false for all but one formation of a domain)'),
    ('plant_sim', 'true', 'start plant_sim'),
    ('out', '', 'plant_sim --out directory (empty: write nothing)'),
    ('rt_priority', '0', 'every node under SCHED_FIFO at this priority, 1-99 (0: the default scheduler)'),
]


def count_agents(config_path):
    """Number of agents of a formation file: the rows of its `weights:` matrix."""
    n = 0
    in_weights = False
    with open(config_path, encoding='utf-8') as f:
        for line in f:
            if line.startswith('weights:'):
                in_weights = True
                rest = line[len('weights:'):].strip()
                if rest.startswith('['):  # flow style: weights: [[...], [...]]
                    return rest.count('[') - 1
                continue
            if in_weights:
                stripped = line.strip()
                if stripped.startswith('-'):
                    n += 1
                elif stripped and not stripped.startswith('#') and not line[0].isspace():
                    break
    if n == 0:
        raise ValueError(f'cannot count the agents of {config_path} (no `weights:` rows)')
    return n


def parse_agents(spec, n):
    """`all`, `1..4` or `1,3` (as agent_node --agents) into a sorted list of agent numbers."""
    spec = spec.strip()
    if spec == 'all':
        return list(range(1, n + 1))
    agents = set()
    for part in spec.split(','):
        part = part.strip()
        if '..' in part:
            a, b = part.split('..', 1)
            agents.update(range(int(a), int(b) + 1))
        else:
            agents.add(int(part))
    bad = [a for a in agents if not 1 <= a <= n]
    if not agents or bad:
        raise ValueError(f'agents `{spec}`: agents are numbered 1..{n}')
    return sorted(agents)


def _flag(value, name):
    v = str(value).strip().lower()
    if v in ('true', '1', 'yes', 'on'):
        return True
    if v in ('false', '0', 'no', 'off', ''):
        return False
    raise ValueError(f'{name} must be true or false, got `{value}`')


def _selection(group):
    if len(group) == 1:
        return ['--agent', str(group[0])], f'agent_{group[0]}'
    if group == list(range(group[0], group[-1] + 1)):
        return ['--agents', f'{group[0]}..{group[-1]}'], f'agents_{group[0]}-{group[-1]}'
    return ['--agents', ','.join(map(str, group))], 'agents_' + '_'.join(map(str, group))


def plan(share_dir, config='', gains='', scenario='sim2', agents='all', agents_per_process='1',
         namespace='', realtime='false', sensing='', output='', steering_point='',
         publish_clock='true', plant_sim='true', out='', rt_priority='0'):
    """The processes to start, as dicts: package, executable, label, arguments, namespace."""
    config = config or os.path.join(share_dir, 'config', 'paper_case.yaml')
    gains = gains or os.path.join(share_dir, 'config', 'gains_paper.yaml')
    k = int(agents_per_process)
    if k < 1:
        raise ValueError(f'agents_per_process must be at least 1, got {k}')
    selected = parse_agents(agents, count_agents(config))
    ns = namespace.strip().strip('/')
    mode = ['--realtime'] if _flag(realtime, 'realtime') else []
    try:
        prio = int(rt_priority)
    except ValueError:
        prio = -1
    if not 0 <= prio <= 99:
        raise ValueError(f'rt_priority must be 0 (the default scheduler) or 1-99, got {rt_priority!r}')
    if prio:
        mode += ['--rt-priority', str(prio)]
    agent_extra = []
    if sensing.strip():
        agent_extra += ['--sensing', sensing.strip()]
    if output.strip():
        agent_extra += ['--output', output.strip()]
    procs = []
    for i in range(0, len(selected), k):
        sel, label = _selection(selected[i:i + k])
        procs.append({
            'package': 'agent_node', 'executable': 'agent_node', 'label': label,
            'arguments': ['--config', config, '--gains', gains] + sel + mode + agent_extra,
            'namespace': ns,
        })
    pilot_extra = ['--steering-point', steering_point.strip()] if steering_point.strip() else []
    procs.append({
        'package': 'pilot_node', 'executable': 'pilot_node', 'label': 'pilot',
        'arguments': ['--config', config, '--scenario', scenario] + mode + pilot_extra,
        'namespace': ns,
    })
    if _flag(plant_sim, 'plant_sim'):
        plant_out = ['--out', out] if out.strip() else []
        if not _flag(publish_clock, 'publish_clock'):
            plant_out += ['--publish-clock', 'false']
        procs.append({
            'package': 'plant_sim', 'executable': 'plant_sim', 'label': 'plant_sim',
            'arguments': ['--config', config, '--scenario', scenario] + plant_out + mode,
            'namespace': ns,
        })
    return procs


def _setup(context, *args, **kwargs):
    from ament_index_python.packages import get_package_share_directory
    from launch.actions import EmitEvent, RegisterEventHandler
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    values = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    actions = []
    for p in plan(get_package_share_directory(PACKAGE), **values):
        node = Node(
            package=p['package'],
            executable=p['executable'],
            # no `name`: one agent_node process hosts several nodes, each named agent_<i>
            namespace=p['namespace'] or None,
            arguments=p['arguments'],
            output='screen',
        )
        actions.append(node)
        # fail-stop, as run_formation.sh without --respawn: any process that exits ends the
        # launch (plant_sim at the end of the run; an agent or the pilot only on failure)
        reason = 'plant_sim ended the run' if p['executable'] == 'plant_sim' \
            else f"{p['label']} exited before the run ended"
        actions.append(RegisterEventHandler(OnProcessExit(
            target_action=node, on_exit=[EmitEvent(event=Shutdown(reason=reason))])))
    return actions


def generate_launch_description():
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=description)
         for name, default, description in ARGUMENTS]
        + [OpaqueFunction(function=_setup)])
