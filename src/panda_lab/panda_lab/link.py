"""The wire between the bridge's franka backend and the simulated lab's control PC, standing in for
the ROS 1 link between frankapy and franka-interface: a local socket (multiprocessing.connection),
one request at a time per client, each answered with the call's value or the error it raised.

The address is a Unix socket per ROS domain (two labs on one machine, each on a domain of its own,
never meet), or `MDE_LAB_ADDRESS`. Plain Python, no ROS.
"""
from __future__ import annotations

import os
import pathlib
import socket
import tempfile
import threading
import time
from multiprocessing.connection import Client, Connection, Listener
from typing import Any

AUTHKEY = b'mde-simulated-lab'
# the FrankaArm calls the control PC answers; nothing else is reachable over the wire
CALLS = ('goto_pose', 'goto_gripper', 'open_gripper', 'stop_skill', 'is_skill_done', 'get_pose', 'get_joints',
         'get_joint_velocities', 'get_gripper_width')


class LinkError(ConnectionError):
    """No control PC to talk to, or the link broke."""


def default_address() -> str:
    if os.environ.get('MDE_LAB_ADDRESS'):
        return os.environ['MDE_LAB_ADDRESS']
    domain = os.environ.get('ROS_DOMAIN_ID', '0') or '0'
    return str(pathlib.Path(tempfile.gettempdir()) / f'mde-lab-{domain}.sock')


class LinkServer:
    """Serves `target`'s CALLS on `address`, a thread per client, until close()."""

    def __init__(self, target: Any, address: str | None = None) -> None:
        self.target = target
        self.address = address or default_address()
        path = pathlib.Path(self.address)
        if path.exists():
            if _answers(self.address):
                raise LinkError(f'another control PC already serves {self.address}')
            path.unlink()   # the socket file of a lab that died
        self._listener = Listener(self.address, family='AF_UNIX', authkey=AUTHKEY)
        self._closing = False
        self._thread = threading.Thread(target=self._accept, daemon=True, name='link')
        self._thread.start()

    def _accept(self) -> None:
        while not self._closing:
            try:
                conn = self._listener.accept()
            except (OSError, EOFError):
                if self._closing:
                    return
                continue
            threading.Thread(target=self._serve, args=(conn,), daemon=True, name='link-client').start()

    def _serve(self, conn: Connection) -> None:
        with conn:
            while True:
                try:
                    name, args, kwargs = conn.recv()
                except (EOFError, OSError):
                    return
                if name == 'ping':
                    reply: tuple = ('ok', 'pong')
                elif name not in CALLS:
                    reply = ('error', 'FrankaArmException', f'the control PC has no call {name!r}')
                else:
                    try:
                        reply = ('ok', getattr(self.target, name)(*args, **kwargs))
                    except Exception as exc:   # every fault goes back to the caller
                        reply = ('error', type(exc).__name__, str(exc))
                try:
                    conn.send(reply)
                except (OSError, EOFError):
                    return

    def close(self) -> None:
        self._closing = True
        self._listener.close()
        try:
            pathlib.Path(self.address).unlink()
        except OSError:
            pass


def _answers(address: str) -> bool:
    try:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.settimeout(1.0)
        s.connect(address)
        s.close()
        return True
    except OSError:
        return False


class LinkClient:
    """One connection to a control PC; calls from several threads are taken one at a time."""

    def __init__(self, address: str | None = None, *, connect_timeout_s: float = 60.0) -> None:
        self.address = address or default_address()
        deadline = time.monotonic() + connect_timeout_s
        while True:
            try:
                self._conn = Client(self.address, family='AF_UNIX', authkey=AUTHKEY)
                break
            except (FileNotFoundError, ConnectionRefusedError, OSError) as exc:
                if time.monotonic() >= deadline:
                    raise LinkError(f'no control PC answers at {self.address} after {connect_timeout_s:g} s ({exc}): '
                                    'is the simulated lab running (panda_lab lab) on this ROS domain?') from None
                time.sleep(0.2)
        self._lock = threading.Lock()

    def call(self, name: str, *args: Any, **kwargs: Any) -> Any:
        with self._lock:
            try:
                self._conn.send((name, args, kwargs))
                reply = self._conn.recv()
            except (EOFError, OSError) as exc:
                raise LinkError(f'the link to the control PC at {self.address} broke: {exc}') from None
        if reply[0] == 'ok':
            return reply[1]
        return _Remote(reply[1], reply[2])

    def close(self) -> None:
        self._conn.close()


class _Remote:
    """An error the control PC raised, to be raised again on this side under its own name."""

    def __init__(self, kind: str, message: str) -> None:
        self.kind, self.message = kind, message
