"""The franka backend's FrankaArm: frankapy's calls, answered by the frankapy adapter
(src/panda_bridge/panda_bridge/frankapy_adapter.py) that holds the real FrankaArm in frankapy's own environment (ROS 1,
Python 3.8), over a local socket. The backend uses it where it would use frankapy's FrankaArm;
frankapy's errors come back under their names (ValueError as ValueError, franka-interface's
errors as FrankaArmException), and a link that breaks raises AdapterLinkError with the address
and what to do.

Each calling thread has a connection of its own (the bridge reads the arm's state while a skill
runs), each made on first use and made again after a break, so an adapter restarted under a
running bridge is found again at the next call. The wire is JSON over
multiprocessing.connection (the adapter's docstring has it). Plain Python, no ROS.
"""
from __future__ import annotations

import json
import os
import threading
import time
from multiprocessing.connection import Client, Connection
from typing import Any

import numpy as np

from .frankapy_adapter import DEFAULT_ADDRESS, DEFAULT_AUTHKEY, PROTOCOL, parse_address

AUTHKEY_ENV = 'MDE_FRANKAPY_ADAPTER_KEY'


class FrankaArmException(Exception):
    """franka-interface reported an error (frankapy's name for it)."""


class AdapterLinkError(ConnectionError):
    """No frankapy adapter answers, or the link to it broke."""


class _Pose:
    """A pose as FrankaArm.get_pose returns it (RigidTransform's attributes)."""

    def __init__(self, translation: Any, rotation: Any, from_frame: str, to_frame: str) -> None:
        self.translation = np.asarray(translation, float).reshape(3)
        self.rotation = np.asarray(rotation, float).reshape(3, 3)
        self.from_frame, self.to_frame = from_frame, to_frame


class AdapterArm:
    """frankapy.FrankaArm's calls that the franka backend makes, through the adapter at `address`
    (HOST:PORT or a Unix socket; default 127.0.0.1:47310). `connect_timeout_s`: how long the
    first connection may wait for an adapter that is still starting."""

    RETRY_S = 0.5     # after a failed connect, calls fail at once for this long

    def __init__(self, address: str = DEFAULT_ADDRESS, *, connect_timeout_s: float = 10.0,
                 call_timeout_s: float = 30.0) -> None:
        self.address = address or DEFAULT_ADDRESS
        self.family, self._where = parse_address(self.address)
        # what the messages name: the address as resolved ($VARIABLES expanded, a bare name's directory)
        self.shown = self._where if isinstance(self._where, str) else f'{self._where[0]}:{self._where[1]}'
        self.authkey = os.environ.get(AUTHKEY_ENV, DEFAULT_AUTHKEY).encode()
        self.call_timeout_s = float(call_timeout_s)
        self._local = threading.local()
        self._down: tuple[float, str] | None = None
        self.hello: dict = {}
        try:
            self.hello = self._call('hello', {}, connect_timeout_s=connect_timeout_s)
        except AdapterLinkError:
            pass      # the bridge serves on: every call says the adapter is missing, and finds it once it is up
        if self.hello and self.hello.get('protocol') != PROTOCOL:
            raise AdapterLinkError(f'the frankapy adapter at {self.shown} speaks protocol {self.hello.get("protocol")}, '
                                   f'this bridge {PROTOCOL}: run this checkout\'s frankapy_adapter.py')

    # --- the link ---------------------------------------------------------------------------
    def _connection(self, connect_timeout_s: float) -> Connection:
        conn = getattr(self._local, 'conn', None)
        if conn is not None:
            return conn
        down = self._down
        if down is not None and time.monotonic() - down[0] < self.RETRY_S:
            raise AdapterLinkError(down[1])      # tried a moment ago: no state read waits on it again
        deadline = time.monotonic() + connect_timeout_s
        while True:
            try:
                conn = Client(self._where, family=self.family, authkey=self.authkey)
                break
            except (OSError, EOFError) as exc:
                if time.monotonic() >= deadline:
                    message = (f'no frankapy adapter answers at {self.shown} ({exc}): start it in frankapy\'s environment '
                               f'(python3 src/panda_bridge/panda_bridge/frankapy_adapter.py --listen {self.shown}; '
                               'docs/real-robot.md)')
                    self._down = (time.monotonic(), message)
                    raise AdapterLinkError(message) from None
                time.sleep(0.1)
            except Exception as exc:   # multiprocessing's AuthenticationError: another key
                raise AdapterLinkError(f'the frankapy adapter at {self.shown} refused this bridge ({exc}): '
                                       f'set the same {AUTHKEY_ENV} on both sides') from None
        self._down = None
        self._local.conn = conn
        return conn

    def _drop(self) -> None:
        conn = getattr(self._local, 'conn', None)
        self._local.conn = None
        if conn is not None:
            try:
                conn.close()
            except OSError:
                pass

    def _call(self, name: str, kwargs: dict, *, connect_timeout_s: float = 1.0) -> Any:
        conn = self._connection(connect_timeout_s)
        try:
            conn.send_bytes(json.dumps({'call': name, 'kwargs': kwargs}).encode())
            if not conn.poll(self.call_timeout_s):
                raise TimeoutError(f'no answer in {self.call_timeout_s:g} s')
            reply = json.loads(conn.recv_bytes().decode())
        except (OSError, EOFError, TimeoutError) as exc:
            self._drop()
            raise AdapterLinkError(f'the link to the frankapy adapter at {self.shown} broke during {name} '
                                   f'({exc or type(exc).__name__}): is the adapter still running?') from None
        if 'ok' in reply:
            return reply['ok']
        kind, message = reply.get('error', 'FrankaArmException'), reply.get('message', '')
        if kind == 'ValueError':
            raise ValueError(message)
        if kind == 'TypeError':
            raise TypeError(message)
        raise FrankaArmException(message if kind == 'FrankaArmException' else f'{kind}: {message}')

    def close(self) -> None:
        self._drop()

    # --- frankapy's calls (their keywords, as frankapy names them) ---------------------------
    def goto_pose(self, tool_pose: Any, duration: float = 3, use_impedance: bool = True, *,
                  cartesian_impedances: Any = None, joint_impedances: Any = None, block: bool = True,
                  ignore_errors: bool = True, ignore_virtual_walls: bool = False, skill_desc: str = 'GoToPose',
                  buffer_time: float = 0.2) -> None:
        pose = {'translation': np.asarray(tool_pose.translation, float).reshape(3).tolist(),
                'rotation': np.asarray(tool_pose.rotation, float).reshape(3, 3).tolist(),
                'from_frame': str(tool_pose.from_frame), 'to_frame': str(tool_pose.to_frame)}
        kw: dict[str, Any] = {'pose': pose, 'duration': float(duration), 'use_impedance': bool(use_impedance),
                              'block': bool(block), 'ignore_errors': bool(ignore_errors),
                              'ignore_virtual_walls': bool(ignore_virtual_walls), 'skill_desc': str(skill_desc),
                              'buffer_time': float(buffer_time)}
        if cartesian_impedances is not None:
            kw['cartesian_impedances'] = [float(v) for v in np.asarray(cartesian_impedances, float).reshape(-1)]
        if joint_impedances is not None:
            kw['joint_impedances'] = [float(v) for v in np.asarray(joint_impedances, float).reshape(-1)]
        self._call('goto_pose', kw)

    def goto_gripper(self, width: float, grasp: bool = False, speed: float = 0.04, force: float = 0.0,
                     epsilon_inner: float = 0.08, epsilon_outer: float = 0.08, block: bool = True,
                     ignore_errors: bool = True, skill_desc: str = 'GoToGripper') -> None:
        self._call('goto_gripper', {'width': float(width), 'grasp': bool(grasp), 'speed': float(speed),
                                    'force': float(force), 'epsilon_inner': float(epsilon_inner),
                                    'epsilon_outer': float(epsilon_outer), 'block': bool(block),
                                    'ignore_errors': bool(ignore_errors), 'skill_desc': str(skill_desc)})

    def open_gripper(self, block: bool = True, skill_desc: str = 'OpenGripper') -> None:
        self._call('open_gripper', {'block': bool(block), 'skill_desc': str(skill_desc)})

    def stop_skill(self) -> None:
        self._call('stop_skill', {})

    def is_skill_done(self, ignore_errors: bool = True) -> bool:
        return bool(self._call('is_skill_done', {'ignore_errors': bool(ignore_errors)}))

    def get_pose(self) -> _Pose:
        d = self._call('get_pose', {})
        return _Pose(d['translation'], d['rotation'], d.get('from_frame', 'franka_tool'), d.get('to_frame', 'world'))

    def get_joints(self) -> np.ndarray:
        return np.asarray(self._call('get_joints', {}), float)

    def get_joint_velocities(self) -> np.ndarray:
        return np.asarray(self._call('get_joint_velocities', {}), float)

    def get_gripper_width(self) -> float:
        return float(self._call('get_gripper_width', {}))
