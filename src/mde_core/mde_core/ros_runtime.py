"""What every node and client shares of rclpy: the process entry helper (init, multi-threaded
spin, clean shutdown on SIGINT/SIGTERM; the launcher stops nodes with SIGINT), and an action client
that does not lose answers (ActionClient, below).

Signals are handled here, not by rclpy. With rclpy's handlers a signal shuts the context down at
once, from a signal handler, and Python's default SIGINT handler then raises KeyboardInterrupt in
the main thread at whatever line it is on. Either can land in the middle of building the node or
the executor (a timer created on a dead context, a half-built executor that fails again when it is
collected): a traceback and exit code 1 instead of a clean stop. Here a signal only sets a flag;
the main thread, which does nothing but wait for that flag while a second thread spins, then shuts
the context down in order. A signal that arrives while the node is being built takes effect once it
is built.
"""
from __future__ import annotations

import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.action import ActionClient as _RclpyActionClient
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future


def run(make_node: Callable[[], Node], *, threads: int = 4, argv: list[str] | None = None) -> int:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    rclpy.init(args=argv if argv is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    failure: list[BaseException] = []
    try:
        node = make_node()
        if not stop.is_set():
            threads = int(getattr(node, 'executor_threads', threads))   # a node may choose (a parameter)
            # threads=1: a SingleThreadedExecutor (no hand-off to a pool thread per callback)
            executor = SingleThreadedExecutor() if threads == 1 else MultiThreadedExecutor(num_threads=threads)
            executor.add_node(node)

            def spin() -> None:
                try:
                    executor.spin()
                except ExternalShutdownException:
                    pass
                except BaseException as exc:
                    # A callback raised: the node dies with it, loudly. Not when it is the stop
                    # itself: the context shut down under a callback in flight (its publish
                    # fails), or between the executor's check of the context and its building of
                    # the next wait set (RCLError "context is not valid", about one stop in 25).
                    if not stop.is_set():
                        failure.append(exc)

            spinner = threading.Thread(target=spin, name='executor', daemon=True)
            spinner.start()
            # Event.wait wakes for signals: their handlers run in this thread
            while spinner.is_alive() and not stop.wait(0.2):
                pass
            # in-flight callbacks see the context go (the bridge stops the arm as a cancel would)
            rclpy.try_shutdown()
            spinner.join(timeout=10.0)
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    if failure:
        raise failure[0]
    return 0


class ActionClient(_RclpyActionClient):
    """rclpy's ActionClient without its lost-response race (rclpy 7.1, Jazzy).

    rclpy sends a goal, cancel or result request first and files the request's sequence number
    for its answer only afterwards. With the client's node on a multi-threaded executor, the answer
    can be taken on an executor thread in between, when the sending thread is preempted: it is
    then dropped ("Ignoring unexpected goal response. There may be more than one action server"),
    and the caller waits until it gives up, as if the server had not answered or had rejected the
    goal. Seen on a loaded machine with one server on the domain. Here a request is sent and filed
    under one lock, and an answer is matched under the same lock; feedback is delivered outside it
    (it may call into this client)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._requests_lock = threading.RLock()

    def wait_until_answering(self, timeout_sec: float) -> bool:
        """wait_for_server, and then until the server answers this client. A listed server may not
        yet know this client's reply readers (discovery is slower on a loaded machine); Fast DDS's
        rmw then waits 100 ms for them and drops the reply, and a first goal sent at once is lost
        without a word (seen: "goal rejected" for a goal the server never saw answered). So this
        asks for the result of a goal that does not exist, every half second, until an answer
        comes: the server answers that at once, with no side effect. Before every goal, since the
        server may be a new process (a respawned bridge) under the same name."""
        deadline = time.monotonic() + timeout_sec
        answered = False
        if not self.wait_for_server(timeout_sec=timeout_sec):
            return False
        pending = []
        while time.monotonic() < deadline:
            request = self._action_type.Impl.GetResultService.Request()
            request.goal_id.uuid = list(uuid.uuid4().bytes)
            with self._requests_lock:
                sequence = self._client_handle.send_result_request(request)
                future = Future()
                self._pending_result_requests[sequence] = future
                self._result_sequence_number_to_goal_id[sequence] = request.goal_id
                future.add_done_callback(self._remove_pending_result_request)
                self.add_future(future)   # (as rclpy's own requests: the callback above expects it)
            pending.append(future)
            resend = min(deadline, time.monotonic() + 0.5)
            while time.monotonic() < resend:
                if any(f.done() for f in pending):
                    answered = True
                    break
                time.sleep(0.01)
            if answered:
                break
        with self._requests_lock:
            for f in pending:   # the unanswered ones are not waited for any more
                if not f.done():
                    self._remove_pending_request(f, self._pending_result_requests)
        return answered

    def send_goal_async(self, *args, **kwargs):
        with self._requests_lock:
            return super().send_goal_async(*args, **kwargs)

    def _cancel_goal_async(self, *args, **kwargs):
        with self._requests_lock:
            return super()._cancel_goal_async(*args, **kwargs)

    def _get_result_async(self, *args, **kwargs):
        with self._requests_lock:
            return super()._get_result_async(*args, **kwargs)

    async def execute(self, taken_data):
        answers = {k: v for k, v in taken_data.items() if k in ('goal', 'cancel', 'result', 'status')}
        if answers:
            with self._requests_lock:
                # (without feedback the parent's execute has nothing to await: it runs to its end here)
                await super().execute(answers)
        if 'feedback' in taken_data:
            await super().execute({'feedback': taken_data['feedback']})


def wait_until_service_answers(client: Any, probe: Any, timeout_sec: float, *, every_s: float = 0.5) -> bool:
    """wait_for_service, and then until the server answers this client: the service twin of
    ActionClient.wait_until_answering (a server that does not yet know this client's reply
    reader drops the reply after 100 ms, and a first request sent at once is lost without a word;
    seen on a loaded machine). `probe` must be a request without side effects (an empty batch);
    it is sent every `every_s` until one is answered. The client's node must be spinning."""
    deadline = time.monotonic() + timeout_sec
    if not client.wait_for_service(timeout_sec=timeout_sec):
        return False
    answered = threading.Event()
    while time.monotonic() < deadline:
        client.call_async(probe).add_done_callback(lambda _f: answered.set())
        if answered.wait(min(every_s, max(0.0, deadline - time.monotonic()))):
            return True
    return answered.is_set()


class SpinThread(threading.Thread):
    """An executor spun in a thread of its own that can be stopped before the executor is shut down.
    rclpy 7.1's `executor.shutdown()` from another thread destroys the guard condition that a
    running `spin()` waits on; the spinning thread then dies in `_wait_for_ready_callbacks`
    ("'NoneType' object has no attribute 'handle'"), seen on a loaded machine when a client closed.
    This thread spins in short slices and leaves its loop when asked, so `close_node` joins it
    first and shuts the executor down after."""

    def __init__(self, executor, *, name: str = 'spin', slice_s: float = 0.05) -> None:
        super().__init__(daemon=True, name=name)
        self.executor, self.slice_s = executor, slice_s
        self._stop_requested = threading.Event()

    def run(self) -> None:
        while not self._stop_requested.is_set():
            try:
                self.executor.spin_once(timeout_sec=self.slice_s)
            except ExternalShutdownException:
                return
            except Exception:
                if self._stop_requested.is_set() or not _context_ok(self.executor):
                    # torn down under us while leaving, or the process's context shut down by a
                    # signal before the node was closed ("failed to create timer: the given
                    # context is not valid"): nothing left to serve
                    return
                raise

    def stop(self, timeout: float = 5.0) -> None:
        self._stop_requested.set()
        self.join(timeout=timeout)


def _context_ok(executor) -> bool:
    try:
        return bool(executor.context.ok())
    except Exception:    # a context already destroyed
        return False


def _wait_for_running_callbacks(executor, timeout_s: float) -> None:
    """Wait for the callbacks a MultiThreadedExecutor handed to its pool to return. rclpy 7.1's
    `Executor.shutdown` does not wait for them (it checks its own flag after setting it), so a
    callback still running when its node is destroyed fails ("cannot use Destroyable because
    destruction was requested") and, its task's exception never read, the process prints it at
    exit. Nothing is submitted any more once the spin thread has stopped."""
    deadline = time.monotonic() + timeout_s
    for task in list(getattr(executor, '_futures', ())):
        while not task.done() and time.monotonic() < deadline:
            time.sleep(0.005)


def close_node(node: Node, executor=None, thread: threading.Thread | None = None, *,
               context: rclpy.context.Context | None = None) -> None:
    """Take a node of this process off the graph for good: its executor stopped (and its spin
    thread joined), its action clients and servers destroyed (rclpy 7.1's destroy_node leaves
    them, and they keep the node and its context's DDS participant alive), the node destroyed and,
    where given, its context shut down and destroyed. Without the last step the participant stays
    on the domain, its UDP ports held, until the garbage collector finds the context."""
    if isinstance(thread, SpinThread):
        thread.stop()              # out of spin_once before the executor's guard goes
    if executor is not None:
        _wait_for_running_callbacks(executor, timeout_s=2.0)
        executor.shutdown(timeout_sec=2.0)
    if thread is not None:
        thread.join(timeout=2.0)   # no callback may still run when the node goes
    for waitable in list(node.waitables):
        if hasattr(waitable, 'destroy'):   # ActionClient, ActionServer
            waitable.destroy()
    node.destroy_node()
    if context is not None:
        rclpy.try_shutdown(context=context)
        context.destroy()
