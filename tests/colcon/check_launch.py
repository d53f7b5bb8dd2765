"""Checks launch/formation.launch.py without ROS 2 launch installed.

python3 check_launch.py INSTALLED_LAUNCH_FILE INSTALL_BASE

Loads the launch file as a module (it imports the launch packages only inside
generate_launch_description), byte-compiles it, and for several sets of launch arguments
takes its process list from plan(share_dir, ...) and checks that
  - every executable it starts is installed at INSTALL_BASE/<package>/lib/<package>/<executable>
    (or INSTALL_BASE/lib/... for --merge-install),
  - every option it passes appears in that executable's own --help,
  - the files it passes (config, gains) exist in the install tree,
  - the agent processes together host exactly the selected agents, each once,
  - a namespace is one the executables take (`-r __ns:=` in their --help),
  - `sensing`, `output`, `steering_point` and `publish_clock` are passed only when set.
and runs generate_launch_description() against recording stand-ins of launch/launch_ros
(not ROS 2 launch) to check that it starts exactly the processes of plan().
Exit status 0 when everything holds; 1 with one line per failure.
"""
import ast
import importlib.util
import os
import py_compile
import re
import subprocess
import sys

EXPECTED_ARGS = {'config', 'gains', 'scenario', 'agents', 'agents_per_process', 'namespace',
                 'realtime', 'sensing', 'output', 'steering_point', 'publish_clock', 'rt_priority'}
# options passed only when their launch argument is set
OPTIONAL = {'--sensing', '--output', '--steering-point', '--publish-clock', '--rt-priority'}

failures = []


def fail(msg):
    failures.append(msg)
    print(f'FAIL: {msg}')


def check_wiring(launch_file, share):
    """generate_launch_description() against stand-ins of the launch packages.

    Not ROS 2 launch: stand-ins that record what the file asks of them, so that the wiring
    from the declared arguments through plan() to the Node actions is exercised here.
    """
    import types
    saved = {k: sys.modules.get(k) for k in STUBBED}
    nodes, declared, handlers = [], [], []

    class Rec:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class Node(Rec):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            nodes.append(kwargs)

    class Declare(Rec):
        def __init__(self, name, **kwargs):
            super().__init__(name, **kwargs)
            declared.append((name, kwargs.get('default_value')))

    class Handler(Rec):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            handlers.append(kwargs)

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    mods = {k: types.ModuleType(k) for k in STUBBED}
    mods['launch'].LaunchDescription = lambda actions: list(actions)
    mods['launch.actions'].DeclareLaunchArgument = Declare
    mods['launch.actions'].OpaqueFunction = lambda function: ('opaque', function)
    mods['launch.actions'].EmitEvent = Rec
    mods['launch.actions'].RegisterEventHandler = Rec
    mods['launch.event_handlers'].OnProcessExit = Handler
    mods['launch.events'].Shutdown = Rec
    mods['launch.substitutions'].LaunchConfiguration = LaunchConfiguration
    mods['launch_ros.actions'].Node = Node
    mods['ament_index_python.packages'].get_package_share_directory = lambda pkg: share
    try:
        sys.modules.update(mods)
        spec = importlib.util.spec_from_file_location('formation_launch_wired', launch_file)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        ld = mod.generate_launch_description()
        opaque = [a for a in ld if isinstance(a, tuple) and a[0] == 'opaque']
        if len(opaque) != 1:
            fail('generate_launch_description(): expected one OpaqueFunction')
            return
        context = dict(declared)
        context.update({'agents_per_process': '2', 'namespace': 'team1', 'realtime': 'true'})
        opaque[0][1](context)
        want = mod.plan(share, **context)
        got = [(n['package'], n['executable'], n['namespace'], n['arguments']) for n in nodes]
        exp = [(p['package'], p['executable'], p['namespace'], p['arguments']) for p in want]
        if got != exp:
            fail(f'generate_launch_description() starts {got}, plan() says {exp}')
        elif [n for n in nodes if 'name' in n]:
            fail('a Node is given a name (it would rename every node of an agent process)')
        elif len(handlers) != len(nodes) or any(h.get('target_action') is None for h in handlers):
            fail(f'{len(handlers)} exit handlers for {len(nodes)} processes (fail-stop: one each)')
        else:
            print(f'ok: generate_launch_description() (stand-ins for launch/launch_ros) declares '
                  f'{len(declared)} arguments and starts the {len(nodes)} processes of plan()')
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v


STUBBED = ['launch', 'launch.actions', 'launch.event_handlers', 'launch.events',
           'launch.substitutions', 'launch_ros', 'launch_ros.actions', 'ament_index_python',
           'ament_index_python.packages']


def main():
    launch_file, install = sys.argv[1], os.path.abspath(sys.argv[2])
    py_compile.compile(launch_file, doraise=True)
    print(f'ok: {launch_file} byte-compiles')

    # the launch file's structure, read without running it
    tree = ast.parse(open(launch_file, encoding='utf-8').read(), launch_file)
    funcs = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    for f in ('generate_launch_description', 'plan'):
        if f not in funcs:
            fail(f'{launch_file} has no function {f}()')
    top_imports = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    for n in top_imports:
        names = [a.name for a in n.names] if isinstance(n, ast.Import) else [n.module or '']
        if any(x.split('.')[0] in ('launch', 'launch_ros', 'ament_index_python') for x in names):
            fail(f'{launch_file}:{n.lineno} imports the launch packages at module level')

    spec = importlib.util.spec_from_file_location('formation_launch', launch_file)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    declared = {name for name, _, _ in mod.ARGUMENTS}
    missing = EXPECTED_ARGS - declared
    if missing:
        fail(f'launch arguments missing: {sorted(missing)}')
    else:
        print(f'ok: launch arguments {sorted(declared)}')

    # what get_package_share_directory(PACKAGE) returns for the installed launch file
    share = os.path.dirname(os.path.dirname(os.path.abspath(launch_file)))
    helps = {}

    def help_of(pkg, exe):
        if (pkg, exe) not in helps:
            # colcon's default isolated layout (install/<pkg>/lib/<pkg>/) or --merge-install
            path = os.path.join(install, pkg, 'lib', pkg, exe)
            if not os.path.exists(path):
                path = os.path.join(install, 'lib', pkg, exe)
            if not os.access(path, os.X_OK):
                fail(f'{path} (started by the launch file) is not installed')
                helps[(pkg, exe)] = None
            else:
                r = subprocess.run([path, '--help'], capture_output=True, text=True, timeout=30)
                opts = set(re.findall(r'^\s+(--[a-z][a-z0-9-]*)', r.stdout, re.M))
                if r.returncode != 0 or not opts:
                    fail(f'{path} --help: status {r.returncode}, no options listed')
                helps[(pkg, exe)] = (path, opts, r.stdout)
        return helps[(pkg, exe)]

    cases = [
        {},
        {'agents_per_process': '2', 'realtime': 'true', 'namespace': 'team1'},
        {'agents': '1,3', 'agents_per_process': '2', 'out': '/tmp/formation_out'},
        {'agents': '2..4', 'agents_per_process': '3', 'plant_sim': 'false'},
        {'config': os.path.join(share, 'config', 'formation_3d.yaml'), 'agents_per_process': '4'},
        {'sensing': 'poses', 'output': 'velocity', 'steering_point': 'poses', 'plant_sim': 'false',
         'realtime': 'true'},
        {'sensing': 'odometry', 'output': 'unicycle', 'namespace': 'team_b',
         'publish_clock': 'false'},
        {'realtime': 'true', 'rt_priority': '20'},
    ]
    for case in cases:
        procs = mod.plan(share, **case)
        label = ' '.join(f'{k}:={v}' for k, v in case.items()) or '(defaults)'
        hosted = []
        for p in procs:
            h = help_of(p['package'], p['executable'])
            if h is None:
                continue
            path, opts, text = h
            args = p['arguments']
            for i, a in enumerate(args):
                if not a.startswith('--'):
                    continue
                if a in opts:
                    continue
                fail(f'[{label}] {p["executable"]} is given {a}, not in its --help')
            for opt in ('--config', '--gains'):
                if opt in args and not os.path.isfile(args[args.index(opt) + 1]):
                    fail(f'[{label}] {p["executable"]} {opt} {args[args.index(opt) + 1]}: no such file')
            if p['namespace'] and '__ns:=' not in text:
                fail(f'[{label}] {p["executable"]} --help shows no `-r __ns:=` for the namespace')
            if p['executable'] == 'agent_node':
                sel = args[args.index('--agent') + 1] if '--agent' in args \
                    else args[args.index('--agents') + 1]
                hosted += mod.parse_agents(sel, 99)
        n = mod.count_agents(case.get('config') or os.path.join(share, 'config', 'paper_case.yaml'))
        want = mod.parse_agents(case.get('agents', 'all'), n)
        if sorted(hosted) != want:
            fail(f'[{label}] agent processes host {sorted(hosted)}, want {want}')
        k = int(case.get('agents_per_process', '1'))
        n_agent_procs = sum(p['executable'] == 'agent_node' for p in procs)
        if n_agent_procs != -(-len(want) // k):
            fail(f'[{label}] {n_agent_procs} agent processes for {len(want)} agents, {k} each')
        exes = [p['executable'] for p in procs]
        if 'pilot_node' not in exes or ('plant_sim' in exes) != (case.get('plant_sim') != 'false'):
            fail(f'[{label}] processes {exes}')
        for arg, opt in (('sensing', '--sensing'), ('output', '--output'),
                         ('steering_point', '--steering-point'), ('publish_clock', '--publish-clock')):
            passed = any(opt in p['arguments'] for p in procs)
            wanted = arg in case and case[arg] != ('true' if arg == 'publish_clock' else '')
            if passed != wanted:
                fail(f'[{label}] {opt} {"passed" if passed else "not passed"} with {arg}={case.get(arg)!r}')
        prio = case.get('rt_priority', '0')
        for p in procs:
            a = p['arguments']
            got = a[a.index('--rt-priority') + 1] if '--rt-priority' in a else '0'
            if got != prio:
                fail(f'[{label}] {p["executable"]} --rt-priority {got}, want {prio}')
        print(f'ok: [{label}] ' + ', '.join(f'{p["executable"]}({p["label"]})' for p in procs))

    check_wiring(launch_file, share)

    if failures:
        print(f'check_launch: {len(failures)} failure(s)')
        return 1
    print('check_launch: the launch file\'s processes and options match the installed executables')
    return 0


if __name__ == '__main__':
    sys.exit(main())
