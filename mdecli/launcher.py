"""The process launcher behind `./mde up` (ros2 launch is not installable from PyPI).

A stack file (YAML) names each node: its package and executable (or an explicit command), its
parameter file, namespace, what it must offer before it counts as ready, and whether it is
respawned when it dies. Each node runs in its own process and process group; its output is
prefixed with its name. The launcher waits until each node's services, actions and topics are
discoverable, reports a node that dies (exit code and last lines), and stops every child on
SIGINT/SIGTERM within a few seconds.
"""
from __future__ import annotations

import collections
import dataclasses
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any, TextIO

import yaml

ROOT = pathlib.Path(__file__).resolve().parent.parent
INSTALL = ROOT / 'ros_ws' / 'install'


class LaunchError(RuntimeError):
    """A stack file that is wrong, or a node that failed to start or died."""


@dataclasses.dataclass
class NodeSpec:
    name: str
    package: str = ''
    executable: str = ''
    command: list[str] = dataclasses.field(default_factory=list)   # instead of package/executable
    namespace: str = ''
    params_file: str = ''
    parameters: dict[str, Any] = dataclasses.field(default_factory=dict)
    respawn: bool = False
    respawn_delay: float = 1.0
    max_respawns: int = 5
    services: list[str] = dataclasses.field(default_factory=list)
    actions: list[str] = dataclasses.field(default_factory=list)
    topics: list[str] = dataclasses.field(default_factory=list)
    env: dict[str, str] = dataclasses.field(default_factory=dict)
    # ROS remappings, {from: to}: e.g. a camera driver's topics onto the names perception reads
    remap: dict[str, str] = dataclasses.field(default_factory=dict)
    # part of one arm (bridge, perception, the arm's planner): `./mde up --arms N` starts one under
    # each arm's namespace (/arm_0, /arm_1, ...); the rest (the stateless model and MDE services,
    # foxglove) once for all
    per_arm: bool = False
    node: str = ''       # the ROS node name where it differs from `name` (an arm's copy: name arm_0/perception)
    # false: a process that is no ROS node (the frankapy adapter): its command is run as written,
    # without --ros-args, parameters or remappings
    ros: bool = True

    def argv(self, base: pathlib.Path = ROOT) -> list[str]:
        if self.command:
            cmd = [sys.executable if c == 'python' else c for c in self.command]
        else:
            cmd = [str(resolve_executable(self.package, self.executable, node=self.name))]
        if not self.ros:
            return cmd
        ros = ['--ros-args', '-r', f'__node:={self.node or self.name}']
        if self.namespace:
            ros += ['-r', f'__ns:={self.namespace if self.namespace.startswith("/") else "/" + self.namespace}']
        if self.params_file:
            ros += ['--params-file', str(_resolve(self.params_file, base))]
        for key, value in self.parameters.items():
            ros += ['-p', f'{key}:={_param_text(value)}']
        for src, dst in self.remap.items():
            ros += ['-r', f'{src}:={dst}']
        return cmd + ros


@dataclasses.dataclass
class StackSpec:
    name: str
    nodes: list[NodeSpec]
    ready_timeout: float = 60.0
    path: pathlib.Path | None = None


ARM_PREFIX = 'arm_'


def arm_names(arms: int, first: int = 0) -> list[str]:
    return [f'{ARM_PREFIX}{k}' for k in range(first, first + arms)]


def expand_arms(stack: StackSpec, arms: int, *, first: int = 0, shared: bool = True) -> StackSpec:
    """The stack with its per-arm nodes started once per arm, each under the arm's namespace
    (/arm_<first>, /arm_<first+1>, ...): their names become `arm_k/<name>`, their readiness names
    and absolute remappings move under the namespace (the nodes name their own topics relative to
    it). `shared=False` leaves out the nodes shared by all arms (another host of the same domain
    runs them: `./mde up --arms N --first-arm K --arms-only`). arms 0: the stack as it is, one arm
    in the root namespace (the default graph's names)."""
    if arms < 0 or first < 0:
        raise LaunchError(f'--arms and --first-arm must not be negative (got {arms}, {first})')
    if arms == 0:
        if not shared:
            raise LaunchError('--arms-only needs --arms N (the arms to start beside shared services elsewhere)')
        return stack
    per_arm = [n for n in stack.nodes if n.per_arm]
    if not per_arm:
        raise LaunchError(f'stack {stack.name} marks no node per_arm: it cannot run several arms')
    nodes = [n for n in stack.nodes if not n.per_arm] if shared else []
    for arm in arm_names(arms, first):
        ns = '/' + arm

        def under(name: str, ns: str = ns) -> str:
            return ns + name if name.startswith('/') else name
        for n in per_arm:
            inner = n.namespace.strip('/')
            nodes.append(dataclasses.replace(
                n, name=f'{arm}/{n.name}', node=n.node or n.name, namespace=ns + (f'/{inner}' if inner else ''),
                services=[under(x) for x in n.services], actions=[under(x) for x in n.actions],
                topics=[under(x) for x in n.topics], remap={under(k): under(v) for k, v in n.remap.items()},
                parameters=dict(n.parameters), env=dict(n.env)))
    return StackSpec(stack.name, nodes, stack.ready_timeout, stack.path)


def _param_text(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_param_text(v) for v in value) + ']'
    return str(value)


def _resolve(path: str, base: pathlib.Path) -> pathlib.Path:
    p = pathlib.Path(path)
    return p if p.is_absolute() else (base / p)


def resolve_executable(package: str, executable: str, *, node: str = '') -> pathlib.Path:
    who = f'node {node!r}: ' if node else ''
    if not package or not executable:
        raise LaunchError(f'{who}needs both "package" and "executable" (or a "command")')
    pkg_dir = INSTALL / package
    if not pkg_dir.is_dir():
        raise LaunchError(f'{who}unknown package {package!r} (not in ros_ws/install; run ./mde setup)')
    exe = pkg_dir / 'lib' / package / executable
    if not exe.is_file():
        have = sorted(p.name for p in (pkg_dir / 'lib' / package).glob('*')) if (pkg_dir / 'lib' / package).is_dir() else []
        raise LaunchError(f'{who}unknown executable {executable!r} in package {package!r} '
                          f'(it has: {", ".join(have) or "none"})')
    return exe


_NODE_KEYS = {f.name for f in dataclasses.fields(NodeSpec)} | {'ready', 'params'}


def _read_stack_file(p: pathlib.Path, shown: str, chain: tuple[pathlib.Path, ...] = ()) -> dict[str, Any]:
    """A stack file's mapping with its `include:` resolved: the included file's nodes first, then
    this file's entries (one with a name the included file has changes that node's keys; a new
    name adds a node), less the nodes named under `remove:`."""
    if not p.is_file():
        raise LaunchError(f'stack file {shown} not found')
    if p in chain:
        raise LaunchError(f'stack file {shown} includes itself: {" -> ".join(str(c.name) for c in chain + (p,))}')
    try:
        raw = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark else ''
        raise LaunchError(f'stack file {shown} is not valid YAML{where}: {getattr(exc, "problem", exc)}') from None
    if not isinstance(raw, dict):
        raise LaunchError(f'stack file {shown} must be a mapping with a non-empty "nodes" list')
    unknown = set(raw) - {'name', 'ready_timeout', 'nodes', 'include', 'remove'}
    if unknown:
        raise LaunchError(f'stack file {shown} has unknown keys {sorted(unknown)} '
                          '(a stack has name, ready_timeout, nodes, include, remove)')
    if 'include' not in raw:
        if raw.get('remove'):
            raise LaunchError(f'stack file {shown}: "remove" needs an "include" to remove nodes from')
        return raw
    base_path = _resolve(str(raw['include']), p.parent)
    base = _read_stack_file(base_path, f'{raw["include"]} (included by {shown})', chain + (p,))
    nodes = [dict(n) if isinstance(n, dict) else n for n in base.get('nodes') or []]
    names = [n.get('name') if isinstance(n, dict) else None for n in nodes]
    for i, entry in enumerate(raw.get('nodes') or []):
        if not isinstance(entry, dict) or not entry.get('name'):
            raise LaunchError(f'stack file {shown}: node #{i + 1} needs a "name"')
        if entry['name'] in names:
            nodes[names.index(entry['name'])].update(entry)
        else:
            nodes.append(dict(entry))
            names.append(entry['name'])
    remove = raw.get('remove') or []
    missing = [r for r in remove if r not in names]
    if missing:
        raise LaunchError(f'stack file {shown}: cannot remove {missing}: {raw["include"]} has {names}')
    nodes = [n for n, name in zip(nodes, names) if name not in set(remove)]
    return {'name': raw.get('name', base.get('name')), 'ready_timeout': raw.get('ready_timeout', base.get('ready_timeout', 60.0)),
            'nodes': nodes}


def load_stack(path: str | os.PathLike, *, check_executables: bool = True, without: Iterable[str] = (),
               only: Iterable[str] = ()) -> StackSpec:
    """`without`: names of nodes to leave out (`./mde up --without foxglove`); `only`: the nodes to
    keep, the rest left out (`./mde up --only mde`, one container per node). A name the stack does
    not have is an error, so a typo does not start what it meant to leave out. A stack file may
    extend another (`include:`, see _read_stack_file)."""
    p = _resolve(str(path), pathlib.Path.cwd())
    raw = _read_stack_file(p, str(path))
    if not isinstance(raw.get('nodes'), list) or not raw['nodes']:
        raise LaunchError(f'stack file {path} must be a mapping with a non-empty "nodes" list')
    kept = set(only)
    nodes, seen = [], set()
    for i, entry in enumerate(raw['nodes']):
        if not isinstance(entry, dict) or not entry.get('name'):
            raise LaunchError(f'stack file {path}: node #{i + 1} needs a "name"')
        unknown = set(entry) - _NODE_KEYS
        if unknown:
            raise LaunchError(f'stack file {path}: node {entry["name"]!r} has unknown keys {sorted(unknown)}')
        if entry['name'] in seen:
            raise LaunchError(f'stack file {path}: node name {entry["name"]!r} appears twice')
        seen.add(entry['name'])
        entry = dict(entry)
        ready = entry.pop('ready', {}) or {}
        if 'params' in entry:
            entry['params_file'] = entry.pop('params')
        spec = NodeSpec(**entry, services=list(ready.get('services', [])), actions=list(ready.get('actions', [])),
                        topics=list(ready.get('topics', [])))
        spec.env = {k: str(v) for k, v in spec.env.items()}
        if not isinstance(spec.remap, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in spec.remap.items()):
            raise LaunchError(f'stack file {path}: node {spec.name!r}: "remap" must map topic names to topic names')
        spec.remap = dict(spec.remap)
        if spec.params_file and not _resolve(spec.params_file, ROOT).is_file():
            raise LaunchError(f'stack file {path}: node {spec.name!r}: parameter file {spec.params_file} not found')
        if not spec.ros:
            given = [k for k in ('parameters', 'params_file', 'remap', 'namespace', 'services', 'actions', 'topics')
                     if getattr(spec, k)]
            if not spec.command or given:
                raise LaunchError(f'stack file {path}: node {spec.name!r} is no ROS node (ros: false): it needs a '
                                  f'"command"' + (f' and takes no {", ".join(given)}' if given else ''))
        if check_executables and not spec.command and spec.name not in set(without) and (not kept or spec.name in kept):
            resolve_executable(spec.package, spec.executable, node=spec.name)
        nodes.append(spec)
    unknown_kept = kept - {n.name for n in nodes}
    if unknown_kept:
        raise LaunchError(f'stack file {path} has no node {", ".join(sorted(unknown_kept))} to keep '
                          f'(it has: {", ".join(n.name for n in nodes)})')
    if kept:
        nodes = [n for n in nodes if n.name in kept]
    left_out = set(without)
    unknown_names = left_out - {n.name for n in nodes}
    if unknown_names:
        raise LaunchError(f'stack file {path} has no node {", ".join(sorted(unknown_names))} to leave out '
                          f'(it has: {", ".join(n.name for n in nodes)})')
    nodes = [n for n in nodes if n.name not in left_out]
    if not nodes:
        raise LaunchError(f'stack file {path}: every node was left out')
    return StackSpec(raw.get('name') or p.stem, nodes, float(raw.get('ready_timeout') or 60.0), p)


class _Child:
    def __init__(self, spec: NodeSpec, out: Callable[[str], None]):
        self.spec = spec
        self.out = out
        self.tail: collections.deque[str] = collections.deque(maxlen=15)
        self.proc: subprocess.Popen[str] | None = None
        self.respawns = 0
        self._reader: threading.Thread | None = None
        # held while a process is being spawned: whoever stops the node waits until it is recorded
        self._spawning = threading.Lock()

    def start(self) -> subprocess.Popen[str]:
        """Start the node's process (its output read in a thread); returns the process. The fork
        runs in a thread of its own: a Ctrl-C or SIGTERM (KeyboardInterrupt, main thread only)
        landing between the fork and the assignment would otherwise leave a node nobody knows to
        stop; here it interrupts the wait, the process is still recorded, and stop() stops it."""
        env = dict(os.environ, PYTHONUNBUFFERED='1', **self.spec.env)
        self.tail.clear()
        box: list[subprocess.Popen[str] | BaseException] = []

        def spawn() -> None:
            with self._spawning:
                try:
                    self.proc = subprocess.Popen(self.spec.argv(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                                 stdin=subprocess.DEVNULL, env=env, cwd=str(ROOT), start_new_session=True,
                                                 text=True, errors='replace', bufsize=1)
                    box.append(self.proc)
                except BaseException as exc:   # handed to the caller below
                    box.append(exc)
                    return
                self._reader = threading.Thread(target=self._read, daemon=True, name=f'out-{self.spec.name}')
                self._reader.start()
        t = threading.Thread(target=spawn, daemon=True, name=f'spawn-{self.spec.name}')
        t.start()
        t.join()
        if isinstance(box[0], BaseException):
            raise box[0]
        return box[0]

    def _read(self) -> None:
        assert self.proc and self.proc.stdout
        for line in self.proc.stdout:
            line = line.rstrip('\n')
            self.tail.append(line)
            self.out(f'[{self.spec.name}] {line}')

    def poll(self) -> int | None:
        with self._spawning:
            pass
        return None if self.proc is None else self.proc.poll()

    def signal(self, sig: int) -> None:
        with self._spawning:   # a process being spawned is recorded first
            pass
        if self.proc and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass

    def wait_output(self) -> None:
        if self._reader:
            self._reader.join(timeout=1.0)


def describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f'killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'killed by signal {-code}'
    return f'exit code {code}'


class Launcher:
    """Starts a stack's nodes; usable as a context manager (tests) or through run_stack (CLI)."""

    def __init__(self, stack: StackSpec, *, out: Callable[[str], None] | None = None, stop_timeout: float = 5.0):
        self.stack = stack
        self.stop_timeout = stop_timeout
        self._lock = threading.Lock()
        self._out = out or _printer(sys.stdout)
        self.children = [_Child(n, self._out) for n in stack.nodes]

    def say(self, msg: str) -> None:
        self._out(f'[mde up] {msg}')

    def __enter__(self) -> Launcher:
        try:
            self.start()
            self.wait_ready()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> None:
        for c in self.children:
            proc = c.start()
            self.say(f'started {c.spec.name} (pid {proc.pid})')

    def pids(self) -> list[int]:
        return [c.proc.pid for c in self.children if c.proc]

    def dead(self) -> list[tuple[_Child, int]]:
        return [(c, code) for c in self.children if (code := c.poll()) is not None]

    def death_report(self, child: _Child, code: int) -> str:
        child.wait_output()
        lines = '\n'.join(f'    {ln}' for ln in list(child.tail)[-8:]) or '    (no output)'
        return f'node {child.spec.name} died ({describe_exit(code)}); its last lines:\n{lines}'

    def wait_ready(self, timeout: float | None = None, *, stop: threading.Event | None = None) -> None:
        """Block until every node's services, actions and topics are discoverable."""
        timeout = self.stack.ready_timeout if timeout is None else timeout
        pending = {c.spec.name: c for c in self.children}
        deadline = time.monotonic() + timeout
        with _GraphProbe() as probe:
            while pending:
                if stop is not None and stop.is_set():
                    raise LaunchError('interrupted while waiting for the nodes')
                for child, code in self.dead():
                    if not self.respawn(child, code, stop):
                        raise LaunchError(self.death_report(child, code))
                services, topics = probe.names()
                for name, c in list(pending.items()):
                    want_srv = c.spec.services + [f'{a}/_action/send_goal' for a in c.spec.actions]
                    if all(s in services for s in want_srv) and all(t in topics for t in c.spec.topics):
                        offered = c.spec.services + c.spec.actions + c.spec.topics
                        self.say(f'{name} ready' + (f': {", ".join(offered)}' if offered else ''))
                        del pending[name]
                if pending and time.monotonic() > deadline:
                    missing = {n: [s for s in c.spec.services + c.spec.actions + c.spec.topics] for n, c in pending.items()}
                    raise LaunchError(f'not ready after {timeout:.0f} s: {missing}')
                time.sleep(0.2)
        self.say(f'all {len(self.children)} nodes ready')

    def respawn(self, child: _Child, code: int, stop: threading.Event | None = None) -> bool:
        """Restart a dead node if its stack entry says `respawn` and it has restarts left."""
        if not child.spec.respawn or child.respawns >= child.spec.max_respawns:
            return False
        self.say(self.death_report(child, code))
        child.respawns += 1
        self.say(f'respawning {child.spec.name} in {child.spec.respawn_delay:.1f} s '
                 f'({child.respawns}/{child.spec.max_respawns})')
        if stop is not None and stop.wait(child.spec.respawn_delay):
            return True   # stopping anyway
        if stop is None:
            time.sleep(child.spec.respawn_delay)
        child.start()
        return True

    def supervise(self, stop: threading.Event) -> int:
        """Watch the children until `stop` is set or one dies for good. Returns an exit code."""
        while not stop.is_set():
            for child, code in self.dead():
                if self.respawn(child, code, stop):
                    continue
                self.say(self.death_report(child, code) + '\n[mde up] stopping the other nodes')
                return 1
            stop.wait(0.2)
        return 0

    def stop(self) -> None:
        """SIGINT every node, then SIGTERM, then SIGKILL, each after a grace period."""
        with self._lock:
            live = [c for c in self.children if c.poll() is None]
            for sig, grace in ((signal.SIGINT, self.stop_timeout), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
                if not live:
                    break
                for c in live:
                    c.signal(sig)
                deadline = time.monotonic() + grace
                while live and time.monotonic() < deadline:
                    live = [c for c in live if c.poll() is None]
                    time.sleep(0.05)
                if live and sig != signal.SIGKILL:
                    self.say(f'{", ".join(c.spec.name for c in live)} still running after {signal.Signals(sig).name}')
            for c in self.children:
                c.wait_output()


class _GraphProbe:
    """A private rclpy context that lists the graph's services and topics."""

    def __enter__(self) -> _GraphProbe:
        import rclpy
        from rclpy.context import Context
        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, args=['--ros-args', '--disable-rosout-logs', '--log-level', 'warn'])
        self.node = rclpy.create_node('mde_launcher_probe', context=self.context, enable_rosout=False)
        return self

    def names(self) -> tuple[set[str], set[str]]:
        services = {n for n, _ in self.node.get_service_names_and_types()}
        topics = {n for n, _ in self.node.get_topic_names_and_types()}
        return services, topics

    def __exit__(self, *exc) -> None:
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)
        self.context.destroy()   # the DDS participant goes now, not when the collector finds it


def _printer(stream: TextIO) -> Callable[[str], None]:
    lock = threading.Lock()

    def out(line: str) -> None:
        with lock:
            stream.write(line + '\n')
            stream.flush()
    return out


def run_stack(config: str, *, without: Iterable[str] = (), only: Iterable[str] = (), arms: int = 0,
              first_arm: int = 0, arms_only: bool = False) -> int:
    """`./mde up`: foreground, until Ctrl-C / SIGTERM or a node dies for good. `arms`: that many
    arms, each under its namespace (expand_arms)."""
    stack = expand_arms(load_stack(config, without=without, only=only), arms, first=first_arm, shared=not arms_only)
    stop = threading.Event()

    def on_signal(signum, _frame):
        if not stop.is_set():
            print(f'\n[mde up] {signal.Signals(signum).name}: stopping {len(stack.nodes)} nodes', flush=True)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    launcher = Launcher(stack)
    domain = os.environ.get('ROS_DOMAIN_ID', '0')
    rng = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    launcher.say(f'stack {stack.name}: {len(stack.nodes)} nodes, ROS_DOMAIN_ID={domain}, discovery {rng}')
    code = 0
    try:
        launcher.start()
        try:
            launcher.wait_ready(stop=stop)
        except LaunchError as exc:
            if stop.is_set():
                return 0
            launcher.say(str(exc))
            return 1
        launcher.say('up; Ctrl-C stops every node')
        code = launcher.supervise(stop)
    finally:
        launcher.stop()
        launcher.say('all nodes stopped')
    return code
