"""The shipped default MDEs (src/mde_estimators/mde_estimators/mde_default): they load, serve every skill
and model, and say what the paper's Table 1 says about the models that are wrong for a skill."""
import math

import numpy as np
import pytest
from mde_core.geometry import quat_from_yaw, quat_multiply
from mde_core.tasks import load_task
from mde_estimators.inference import DeviationEstimator
from mde_models.models import MODEL_NAMES, make_model

from mde_core import skills


@pytest.fixture(scope='module')
def shipped():
    return DeviationEstimator.load()


def test_shipped_artifacts_serve_every_skill_and_model(shipped):
    assert shipped.models == sorted(MODEL_NAMES)
    assert shipped.skills == sorted(skills.SKILLS)
    meta = shipped.metadata
    assert meta['training_data']['bags_sha256'] and meta['training_data']['transitions'] > 500
    assert shipped.d_max('open_drawer', 'analytical_drawer') == pytest.approx(0.06)


def test_the_model_wrong_for_a_skill_gets_a_high_predicted_deviation(shipped):
    box = load_task('rod_in_box')
    drawer = load_task('rod_in_drawer')
    rng = np.random.default_rng(5)
    grasp = make_model('analytical_pick_place')
    held, drops, pulls, starts = [], [], [], []
    for _ in range(10):
        s = box.start_state(rng)
        h = grasp.predict_one(s, skills.pick_calls(s, 'rod_0', n=1)[0], box).next_state
        for c in skills.drop_calls(h, box):
            held.append(h)
            drops.append(c)
        d = drawer.start_state(rng)
        for c in skills.drawer_calls(d, drawer):
            starts.append(d)
            pulls.append(c)
    # the drawer model never moves a rod: dropping one is far off
    assert np.mean(shipped.predict('analytical_drawer', held, drops, box) >= 0.08) > 0.9
    # the pick-and-place model knows nothing of the drawer
    assert np.mean(shipped.predict('analytical_pick_place', starts, pulls, drawer) >= 0.06) > 0.9
    # and the drawer model is right for pulls that catch the handle
    assert np.mean(shipped.predict('analytical_drawer', starts, pulls, drawer) < 0.06) > 0.8


def test_a_drop_after_an_end_grasp_is_predicted_worse_than_after_a_centre_grasp(shipped):
    task = load_task('rod_in_box')
    grasp = make_model('analytical_pick_place')
    rng = np.random.default_rng(11)
    higher = 0
    n = 0
    for _ in range(10):
        s = task.start_state(rng)
        centre, end = skills.pick_calls(s, 'rod_0', n=2)
        hc = grasp.predict_one(s, centre, task).next_state
        drop = skills.drop_calls(hc, task, n=1)[0]   # the same release pose after either grasp
        # an end grasp: the rod pivots in the fingers; perceived as hanging tilted from the grasp point
        he = grasp.predict_one(s, end, task).next_state
        rod = he.object('rod_0')
        tilt = math.radians(40)
        axis = np.array([math.cos(rod.yaw) * math.cos(tilt), math.sin(rod.yaw) * math.cos(tilt), -math.sin(tilt)])
        along = float(np.dot(he.ee_position - rod.position, rod.axis))
        rod.position = he.ee_position - along * axis
        rod.quaternion = quat_multiply(quat_from_yaw(rod.yaw), [math.cos(tilt / 2), 0.0, math.sin(tilt / 2), 0.0])
        d = shipped.predict('analytical_pick_place', [hc, he], [drop, drop], task)
        higher += int(d[1] > d[0])
        n += 1
    assert higher >= 0.8 * n
