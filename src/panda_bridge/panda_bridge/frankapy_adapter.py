#!/usr/bin/env python3
"""frankapy_adapter: the bridge's frankapy, in frankapy's own environment.

frankapy (iamlab-cmu) is ROS 1: rospy and actionlib on Python 3.8 (Noetic), and FrankaArm()
starts a ROS 1 node of its own. The bridge is a ROS 2 Jazzy node on Python 3.11. No process can
hold both, so this small server holds the FrankaArm in frankapy's environment and answers the
bridge's franka backend (panda_bridge.frankapy_link) over a local socket.

    python3 frankapy_adapter.py                       # 127.0.0.1:47310, FrankaArm from frankapy
    python3 frankapy_adapter.py --listen /run/mde/frankapy.sock
    python3 frankapy_adapter.py --franka-module panda_lab.frankapy   # the simulated lab's stand-in

It needs only Python 3.8's standard library and the FrankaArm's module (autolab_core for poses,
where it is installed, as frankapy has it); nothing of this project: copy this one file to
frankapy's machine, or run it from a checkout, where `import frankapy` works and
franka-interface's ROS master is reachable (docs/real-robot.md). The bridge imports its wire
constants and parse_address from it (panda_bridge.frankapy_link), so both sides read one file.

The wire: multiprocessing.connection (an authenticated socket), one JSON object a message, so
that neither side unpickles the other's objects (and numpy 1 on Noetic never meets numpy 2).

    request  {"call": "goto_pose", "kwargs": {...}}
    reply    {"ok": <value>}   or   {"error": "<ExceptionClass>", "message": "<its words>"}

The calls are the FrankaArm methods the backend uses, with frankapy's own keywords: a pose goes
as {"translation": [3], "rotation": [[3]x3], "from_frame", "to_frame"} and is made a
RigidTransform here; numpy arrays come back as lists. `hello` says the protocol, the FrankaArm's
module and this Python. Each connection is served by a thread of its own (the bridge reads the
arm's state on one while a skill runs on another). A connection that drops while a skill it sent
is active stops that skill (stop_skill): the arm does not go on alone after its bridge is gone.
"""
import argparse
import importlib
import json
import logging
import os
import pathlib
import signal
import socket
import sys
import tempfile
import threading
from multiprocessing.connection import Listener

PROTOCOL = 1
DEFAULT_ADDRESS = '127.0.0.1:47310'
DEFAULT_AUTHKEY = 'mde-frankapy-adapter'

# the FrankaArm calls the bridge may make, and the keywords each takes (frankapy's names)
CALLS = {
    'goto_pose': ('duration', 'use_impedance', 'cartesian_impedances', 'joint_impedances', 'block',
                  'ignore_errors', 'ignore_virtual_walls', 'skill_desc', 'buffer_time'),
    'goto_gripper': ('width', 'grasp', 'speed', 'force', 'epsilon_inner', 'epsilon_outer', 'block',
                     'ignore_errors', 'skill_desc'),
    'open_gripper': ('block', 'skill_desc'),
    'stop_skill': (),
    'is_skill_done': ('ignore_errors',),
    'get_pose': (),
    'get_joints': (),
    'get_joint_velocities': (),
    'get_gripper_width': (),
}
SKILL_CALLS = ('goto_pose', 'goto_gripper', 'open_gripper')

log = logging.getLogger('frankapy_adapter')


def parse_address(text):
    """('AF_INET', (host, port)) for HOST:PORT, else ('AF_UNIX', path): a bare name lies in the
    temporary directory. $VARIABLES are expanded (e.g. $ROS_DOMAIN_ID). The bridge reads an
    address the same way (panda_bridge.frankapy_link.parse_address)."""
    text = os.path.expandvars(str(text).strip())
    if not text:
        raise ValueError('an empty adapter address: HOST:PORT or a socket path')
    host, sep, port = text.rpartition(':')
    if sep and '/' not in text and port.isdigit():
        return 'AF_INET', (host or '127.0.0.1', int(port))
    if '/' not in text:
        text = str(pathlib.Path(tempfile.gettempdir()) / text)
    return 'AF_UNIX', text


class _Pose:
    """RigidTransform's attributes, where autolab_core is not installed (the stand-in reads these)."""

    def __init__(self, rotation, translation, from_frame, to_frame):
        self.rotation, self.translation = rotation, translation
        self.from_frame, self.to_frame = from_frame, to_frame


def make_pose(d):
    rotation = [[float(v) for v in row] for row in d['rotation']]
    translation = [float(v) for v in d['translation']]
    from_frame, to_frame = str(d.get('from_frame', 'franka_tool')), str(d.get('to_frame', 'world'))
    try:
        import numpy as np
        from autolab_core import RigidTransform
    except ImportError:
        return _Pose(rotation, translation, from_frame, to_frame)
    return RigidTransform(rotation=np.array(rotation), translation=np.array(translation),
                          from_frame=from_frame, to_frame=to_frame)


def plain(value):
    """A FrankaArm's answer as JSON: arrays as lists, a pose as its parts."""
    if hasattr(value, 'rotation') and hasattr(value, 'translation'):
        return {'translation': plain(value.translation), 'rotation': plain(value.rotation),
                'from_frame': str(getattr(value, 'from_frame', '')), 'to_frame': str(getattr(value, 'to_frame', ''))}
    if hasattr(value, 'tolist'):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return float(value)


class Adapter:
    """Serves one FrankaArm's CALLS on `address` until close()."""

    def __init__(self, arm, address=DEFAULT_ADDRESS, authkey=DEFAULT_AUTHKEY, franka_module='frankapy'):
        self.arm = arm
        self.franka_module = franka_module
        self.family, self.address = parse_address(address)
        if self.family == 'AF_UNIX' and os.path.exists(self.address):
            os.unlink(self.address)     # a socket file left by an adapter that died
        self._listener = Listener(self.address, family=self.family, authkey=authkey.encode())
        self._closing = threading.Event()
        self._skill_owner = None        # the connection whose skill may be active
        self._connections = set()
        self._owner_lock = threading.Lock()
        self._thread = threading.Thread(target=self._accept, name='accept')
        self._thread.daemon = True

    def start(self):
        self._thread.start()
        return self

    def where(self):
        if self.family == 'AF_INET':
            return f'{self.address[0]}:{self.address[1]}'
        return self.address

    def _accept(self):
        while not self._closing.is_set():
            try:
                conn = self._listener.accept()
            except Exception as exc:    # a client with the wrong key, or the listener closed
                if self._closing.is_set():
                    return
                log.warning('a client was not accepted: %s', exc)
                continue
            t = threading.Thread(target=self._serve, args=(conn,), name='client')
            t.daemon = True
            t.start()

    def _serve(self, conn):
        me = object()
        with self._owner_lock:
            self._connections.add(conn)
        try:
            while not self._closing.is_set():
                try:
                    request = json.loads(conn.recv_bytes().decode('utf-8'))
                except (EOFError, OSError):
                    return
                except ValueError as exc:
                    reply = {'error': 'ValueError', 'message': f'a request that is not JSON: {exc}'}
                else:
                    reply = self.answer(request, me)
                try:
                    conn.send_bytes(json.dumps(reply).encode('utf-8'))
                except (EOFError, OSError, TypeError, ValueError) as exc:
                    log.warning('could not answer %s: %s', request.get('call') if isinstance(request, dict) else '?', exc)
                    return
        finally:
            with self._owner_lock:
                self._connections.discard(conn)
            conn.close()
            self._dropped(me)

    def _dropped(self, me):
        with self._owner_lock:
            mine = self._skill_owner is me
            if mine:
                self._skill_owner = None
        if mine and not self._closing.is_set():
            try:
                if not self.arm.is_skill_done():
                    log.warning('the bridge that sent the active skill is gone: stopping the skill')
                    self.arm.stop_skill()
            except Exception as exc:
                log.error('could not stop the skill of a bridge that is gone: %s', exc)

    def answer(self, request, me=None):
        """One request's reply, never raising."""
        if not isinstance(request, dict) or not isinstance(request.get('call'), str):
            return {'error': 'ValueError', 'message': 'a request is {"call": name, "kwargs": {...}}'}
        name, kwargs = request['call'], request.get('kwargs') or {}
        if not isinstance(kwargs, dict):
            return {'error': 'ValueError', 'message': f'{name}: kwargs must be an object'}
        if name == 'hello':
            return {'ok': {'protocol': PROTOCOL, 'franka_module': self.franka_module,
                           'python': '.'.join(str(v) for v in sys.version_info[:3]), 'pid': os.getpid()}}
        if name not in CALLS:
            return {'error': 'ValueError', 'message': f"the adapter has no call {name!r} (it has {', '.join(sorted(CALLS))})"}
        allowed = CALLS[name] + (('pose',) if name == 'goto_pose' else ())
        unknown = sorted(set(kwargs) - set(allowed))
        if unknown:
            return {'error': 'TypeError', 'message': f"{name}() got unexpected keyword arguments {', '.join(unknown)}"}
        try:
            if name == 'goto_pose':
                kwargs = dict(kwargs)
                pose = make_pose(kwargs.pop('pose'))
                value = self.arm.goto_pose(pose, **kwargs)
            else:
                value = getattr(self.arm, name)(**kwargs)
            if name in SKILL_CALLS and me is not None:
                with self._owner_lock:
                    self._skill_owner = me
            return {'ok': plain(value)}
        except Exception as exc:    # frankapy's errors go back to the bridge under their own names
            return {'error': type(exc).__name__, 'message': str(exc)}

    def close(self):
        """Stop serving: the listener and every client's connection close (the clients see the
        link break, as when the adapter's process ends); an active skill is left to the arm."""
        self._closing.set()
        try:
            self._listener.close()
        except OSError:
            pass
        with self._owner_lock:
            connections = list(self._connections)
        for conn in connections:
            # shut down, not just closed: the thread blocked reading it wakes with EOF and ends
            try:
                family = socket.AF_INET if self.family == 'AF_INET' else socket.AF_UNIX
                dup = socket.fromfd(conn.fileno(), family, socket.SOCK_STREAM)
                dup.shutdown(socket.SHUT_RDWR)
                dup.close()
            except OSError:
                pass
        if self.family == 'AF_UNIX':
            try:
                os.unlink(self.address)
            except OSError:
                pass


def main(argv=None):
    ap = argparse.ArgumentParser(description="Serve frankapy's FrankaArm to the bridge's franka backend.")
    ap.add_argument('--listen', default=os.environ.get('MDE_FRANKAPY_ADAPTER', DEFAULT_ADDRESS),
                    help='HOST:PORT, or a Unix socket path (a bare name: in the temporary directory); '
                         '$VARIABLES expanded (default %(default)s, or $MDE_FRANKAPY_ADAPTER)')
    ap.add_argument('--franka-module', default='frankapy',
                    help="the module FrankaArm comes from: frankapy on a real cell, panda_lab.frankapy for the simulated lab")
    ap.add_argument('--authkey-env', default='MDE_FRANKAPY_ADAPTER_KEY',
                    help='the environment variable holding the shared key (default: a fixed key; set one when '
                         'listening beyond localhost)')
    ap.add_argument('--rosnode-name', default='franka_arm_client', help="FrankaArm's ROS 1 node name")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format='[frankapy_adapter] %(levelname)s %(message)s')
    try:
        FrankaArm = importlib.import_module(args.franka_module).FrankaArm
    except (ImportError, AttributeError) as exc:
        log.error('cannot import FrankaArm from %s (%s): run the adapter in frankapy\'s environment '
                  '(source its catkin workspace and venv, docs/real-robot.md)', args.franka_module, exc)
        return 2
    try:
        arm = FrankaArm(rosnode_name=args.rosnode_name)
    except Exception as exc:    # frankapy raises when franka-interface or the ROS master does not answer
        log.error('%s.FrankaArm could not reach franka-interface: %s', args.franka_module, exc)
        return 3
    try:
        adapter = Adapter(arm, args.listen, os.environ.get(args.authkey_env, DEFAULT_AUTHKEY), args.franka_module)
    except (OSError, ValueError) as exc:
        log.error('cannot listen on %s: %s', args.listen, exc)
        return 4
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    adapter.start()
    log.info('serving %s.FrankaArm on %s (protocol %d, Python %d.%d)', args.franka_module, adapter.where(), PROTOCOL,
             sys.version_info[0], sys.version_info[1])
    sys.stdout.flush()
    while not stop.wait(0.5):
        pass
    adapter.close()
    log.info('stopped')
    return 0


if __name__ == '__main__':
    sys.exit(main())
