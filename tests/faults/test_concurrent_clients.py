"""Ten clients call one model service at once, each with its own scene: every one gets the
answer to its own request (no mixed-up replies, none lost), for an analytical model and for the
simulator, whose service owns a single MuJoCo data buffer. Each client is a process of its own
(its own DDS participant), as the planners of several arms are: ten participants made and
destroyed in one process once hung this test in Fast DDS's participant teardown (a busy wait in
`set_listener` that never ended)."""
import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

from mdecli.launcher import NodeSpec

pytestmark = pytest.mark.graph

CLIENTS = 10
CLIENT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '_predict_client.py')


def scenes(n):
    """The clients' scenes: n start states, five picks each (the client process builds its own)."""
    from mde_core.tasks import load_task

    from mde_core import skills
    task = load_task('rod_in_box')
    out = []
    for i in range(n):
        state = task.start_state(np.random.default_rng(100 + i))
        calls = skills.pick_calls(state, 'rod_0', n=3) + skills.pick_calls(state, 'rod_1', n=2)
        out.append((state, calls))
    return task, out


class _Client:
    """A client process and the lines it prints, each one signalled as it comes."""

    def __init__(self, model: str, index: int) -> None:
        self.proc = subprocess.Popen([sys.executable, CLIENT, model, str(index)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self.cond = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self.cond:
                self.lines.append(line.strip())
                self.cond.notify_all()
        with self.cond:
            self.lines.append('<exited>')
            self.cond.notify_all()

    def line(self, n: int, timeout: float) -> str:
        """The n-th line it printed (0 first), '<exited>' if it ended before, '' if none in time."""
        with self.cond:
            self.cond.wait_for(lambda: len(self.lines) > n or '<exited>' in self.lines, timeout)
            return self.lines[n] if len(self.lines) > n else ('<exited>' if '<exited>' in self.lines else '')

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)


@pytest.mark.parametrize('model', ['analytical_pick_place', 'simulator'])
def test_ten_clients_at_once_each_get_their_own_answer(launch, model):
    from mde_models.models import make_model

    launch([NodeSpec(name=model, package='mde_models', executable='model_service', namespace='models',
                     params_file='config/params/models.yaml', services=[f'/models/{model}/predict'])])
    task, all_scenes = scenes(CLIENTS)
    expected = [make_model(model).predict([s] * len(c), c, task) for s, c in all_scenes]

    clients = [_Client(model, i) for i in range(CLIENTS)]
    try:
        for i, c in enumerate(clients):   # each one answered once already: no first reply left to lose
            assert c.line(0, 90.0) == 'ready', f'client {i}: {c.line(0, 0.0) or "nothing in 90 s"}'
        for c in clients:                 # then all at once
            assert c.proc.stdin is not None
            c.proc.stdin.write('go\n')
            c.proc.stdin.flush()
        answers = []
        for i, c in enumerate(clients):
            got = c.line(1, 90.0)
            assert got.startswith('{'), f'client {i}: {got or "no answer in 90 s"}'
            answers.append(json.loads(got))
        for i, (res, exp) in enumerate(zip(answers, expected)):
            assert 'error' not in res, f'client {i}: {res["error"]}'
            assert res['success'], res['message']
            assert len(res['next_states']) == len(exp)
            for objects, cost, ok, e in zip(res['next_states'], res['costs'], res['applicable'], exp):
                assert ok == e.applicable and cost == pytest.approx(e.cost), f'client {i}'
                for (name, position), eo in zip(objects, e.next_state.objects):
                    assert name == eo.name
                    assert position == pytest.approx(eo.position, abs=1e-6), f'client {i}: {name}'
        # the scenes differ, so a reply meant for another client could not have passed
        assert len({tuple(np.round(all_scenes[i][0].object('rod_0').position, 4)) for i in range(CLIENTS)}) == CLIENTS
    finally:
        for c in clients:
            c.stop()
