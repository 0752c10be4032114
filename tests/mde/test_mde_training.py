"""The network, the asymmetric loss, labelling and the trainer on recorded transitions."""
import json
import math

import numpy as np
import pytest

torch = pytest.importorskip('torch')


def test_asymmetric_loss_charges_underestimates_more():
    from mde_estimators.network import asymmetric_loss
    d = torch.tensor([1.0])
    under = float(asymmetric_loss(torch.tensor([0.5]), d))
    over = float(asymmetric_loss(torch.tensor([1.5]), d))
    assert under == pytest.approx(3 * 0.25) and over == pytest.approx(0.25)
    assert float(asymmetric_loss(d, d)) == 0.0


def test_c1_above_c2_makes_a_net_underestimate_less_often():
    """On noisy labels, the asymmetric loss moves the fit up: fewer underestimates than with c1 = c2."""
    from mde_estimators.network import TrainConfig, train_net
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (600, 3))
    d = 0.05 + 0.03 * np.abs(x[:, 0]) + rng.normal(0, 0.01, 600)
    rates = {}
    for c1 in (1.0, 3.0):
        tn = train_net('pick', 'm', x, d, TrainConfig(c1=c1, c2=1.0, max_epochs=60, patience=15, noise_copies=0))
        with torch.no_grad():
            out = tn.net(torch.tensor((x - tn.x_mean) / tn.x_std, dtype=torch.float32)).squeeze(1).numpy()
        rates[c1] = float(np.mean(out * tn.y_std + tn.y_mean < d))
    assert rates[3.0] < rates[1.0] - 0.1, rates


def test_labels_are_the_deviation_of_each_models_prediction(small_bags):
    from mde_estimators.bags import read_transitions
    from mde_estimators.deviation import state_deviation
    from mde_estimators.labels import label_transitions
    from mde_models.models import make_model
    trs = [r.transition for r in read_transitions([small_bags[1]])][:12]
    rows = label_transitions(trs, ['analytical_pick_place', 'analytical_drawer'])
    assert len(rows) == 2 * len(trs)
    model = make_model('analytical_pick_place')
    for r in rows:
        if r['model'] != 'analytical_pick_place':
            continue
        t = trs[r['index']]
        p = model.predict_one(t.state, t.skill, t.task)
        assert r['applicable'] == p.applicable
        if p.applicable:
            assert r['d'] == pytest.approx(state_deviation(p.next_state, t.next_state))
        else:
            assert math.isnan(r['d'])


def test_train_writes_artifacts_and_the_accuracy_table(trained, small_bags):
    from mde_estimators.bags import bag_hash
    from mde_estimators.inference import DeviationEstimator
    meta = json.loads((trained / 'metadata.json').read_text())
    assert meta['training_data']['bags_sha256'] == bag_hash([small_bags[0]])
    assert {(e['skill'], e['model']) for e in meta['estimators']} >= {('pick', 'simulator'), ('lift_and_drop', 'simulator')}
    assert meta['features']['pick'][0] == 'xy_ee_rod'
    est = DeviationEstimator.load(trained)
    assert est.d_max('lift_and_drop', 'analytical_pick_place') == pytest.approx(0.08)
    table = (trained / 'accuracy.md').read_text()
    assert '| pick | analytical_pick_place |' in table and 'false "holds"' in table
    acc = json.loads((trained / 'accuracy.json').read_text())
    row = next(r for r in acc['rows'] if r['skill'] == 'lift_and_drop' and r['model'] == 'analytical_drawer')
    # the drawer model does not move a dropped rod: its MDE must say so on held-out transitions
    assert row['mean_d'] > 0.1 and row['mean_d_hat'] > row['d_max']
    assert (trained / 'accuracy.png').stat().st_size > 10_000


def test_predictions_match_after_a_reload_and_refuse_unknown_names(trained, small_bags, tmp_path):
    """A net trained here predicts, after save_artifacts and a load, what it predicted in memory
    before it was saved (weights and scalers both went through the file)."""
    from mde_estimators.artifacts import save_artifacts
    from mde_estimators.bags import read_transitions
    from mde_estimators.errors import MdeError
    from mde_estimators.features import features
    from mde_estimators.inference import DeviationEstimator
    from mde_estimators.network import TrainConfig, train_net
    recs = read_transitions([small_bags[1]])
    states = [r.transition.state for r in recs]
    calls = [r.transition.skill for r in recs]
    picks = [i for i, c in enumerate(calls) if c.skill == 'pick']
    idx, x = features([states[i] for i in picks], [calls[i] for i in picks], 'rod_in_box')['pick']
    rng = np.random.default_rng(0)
    cfg = TrainConfig(max_epochs=5, patience=5)
    net = train_net('pick', 'simulator', x, rng.uniform(0.0, 0.05, len(x)), cfg)
    with torch.no_grad():
        xs = torch.tensor((x - net.x_mean) / net.x_std, dtype=torch.float32)
        before = net.net(xs).squeeze(1).numpy().astype(np.float64) * net.y_std + net.y_mean
    after = DeviationEstimator.load(save_artifacts(tmp_path / 'one', [net], cfg)).predict(
        'simulator', [states[picks[i]] for i in idx], [calls[picks[i]] for i in idx], 'rod_in_box')
    assert after.shape == before.shape and (before > 0).sum() >= len(before) // 2, before
    np.testing.assert_allclose(after, np.maximum(before, 0.0), rtol=1e-5, atol=1e-7)   # the clip at 0 is predict's
    est = DeviationEstimator.load(trained)
    with pytest.raises(MdeError, match="no MDE for model 'physics'"):
        est.predict('physics', states, calls, 'rod_in_box')
    from mde_core.world import SkillCall
    with pytest.raises(MdeError, match="no MDE for skill 'open_drawer'"):
        est.predict('simulator', states[:1], [SkillCall('open_drawer', 'drawer', [0.5, 0, 0.09, 0, 0.15])], 'rod_in_box')


def test_the_train_command_takes_a_seed_and_the_metadata_records_it(tmp_path, small_bags):
    from mde_estimators.inference import DeviationEstimator

    from mdecli.__main__ import main
    out = tmp_path / 'seeded'
    assert main(['train', '--bags', str(small_bags[0]), '--test-bags', str(small_bags[1]), '--out', str(out),
                 '--seed', '3']) == 0
    meta = json.loads((out / 'metadata.json').read_text())
    assert meta['train_config']['seed'] == 3
    assert DeviationEstimator.load(out).metadata['train_config']['seed'] == 3


def test_refining_given_mdes_starts_from_their_weights_keeps_the_rest_and_says_so(tmp_path, trained, small_bags):
    """./mde train --init: the given MDEs' weights and scalers are the start, the new bags the data;
    an MDE the new bags have (almost) nothing for is kept as it is; the metadata names the start.
    Refining never comes back worse on its own validation split than the net it started from."""
    import numpy as np
    from mde_estimators.inference import DeviationEstimator
    from mde_estimators.network import TrainConfig

    from mdecli.train import train
    start = DeviationEstimator.load(trained)
    out = tmp_path / 'refined'
    rc = train([str(small_bags[1])], str(out), test_bags=[str(small_bags[0])], quiet=True,
               models=['analytical_pick_place', 'analytical_drawer', 'simulator'],
               config=TrainConfig(max_epochs=40, patience=10), init=str(trained))
    assert rc == 0
    refined = DeviationEstimator.load(out)
    meta = refined.metadata
    assert meta['training_data']['refined_from']['weights_sha256'] == start.hash
    assert set(refined._nets) >= set(start._nets)       # nothing lost
    for key, given in start._nets.items():
        new = refined._nets[key]
        assert np.allclose(new.x_mean, given.x_mean) and np.allclose(new.x_std, given.x_std)   # the same scalers
    # the refined nets are the given ones moved, not new nets: close to them where trained briefly
    states, calls = [], []
    from mde_estimators import bags as bagmod
    for r in bagmod.read_transitions([small_bags[1]])[:20]:
        states.append(r.transition.state)
        calls.append(r.transition.skill)
    for model in start.models:
        a = start.predict(model, states, calls, 'rod_in_box')
        b = refined.predict(model, states, calls, 'rod_in_box')
        assert np.all(np.isfinite(b))
        assert float(np.abs(a - b).mean()) < 0.05, model
    # a start that is not an artifact directory is refused with one line
    assert train([str(small_bags[1])], str(tmp_path / 'x'), quiet=True, init=str(tmp_path / 'nowhere')) == 2


def test_seed_ranges_are_written_down_once_and_the_artifacts_record_their_bags(tmp_path, small_bags):
    import json

    from mde_core import seeds
    from mdecli.__main__ import main
    r = seeds.ranges()
    assert seeds.purpose(10003) == 'evaluation' and seeds.purpose(5) == 'training'
    spans = sorted(r.values())
    assert all(a[1] < b[0] for a, b in zip(spans, spans[1:])), 'the ranges overlap'
    assert seeds.seed_ranges(['rod_in_box-direct-3', 'rod_in_box-direct-12', 'x-direct-40001', 'goal-abc',
                              '20261224-090126-238802']) == \
        {'training': [3, 12], 'refinement': [40001, 40001]}
    # a collection into the evaluation's seeds is refused, with what to do
    assert main(['collect', '--direct', '--task', 'rod_in_box', '--episodes', '3', '--seed', '9999',
                 '--out', str(tmp_path / 'x')]) == 2
    assert not (tmp_path / 'x').exists()
    out = tmp_path / 'art'
    assert main(['train', '--bags', str(small_bags[0]), '--test-bags', str(small_bags[1]), '--out', str(out)]) == 0
    meta = json.loads((out / 'metadata.json').read_text())['training_data']
    assert set(meta['seed_ranges']) <= set(r) | {'unassigned'} and meta['seed_ranges']


def _default_message(store, msgtype):
    """A rosbags message of `msgtype` with every field at its zero value."""
    cls = store.types[msgtype]
    zero = {'string': '', 'bool': False}

    def value(desc):
        node, detail = desc
        if node.name == 'BASE':
            return zero.get(detail[0], 0)
        if node.name == 'NAME':
            return _default_message(store, detail)
        if node.name == 'SEQUENCE':
            inner = detail[0]
            return np.zeros(0, dtype=inner[1][0]) if inner[0].name == 'BASE' and inner[1][0] != 'string' else []
        raise AssertionError(desc)
    return cls(**{name: value(desc) for name, desc in store.fielddefs[msgtype][1]})


def _bag_of_another_version(tmp_path, edit):
    """A bag really recorded with edited copies of the interface's .msg files."""
    import shutil

    from mde_estimators import bags
    msgs = tmp_path / 'msg'
    shutil.copytree(bags.interface_msg_dir(), msgs)
    edit(msgs)
    store = bags.interface_typestore(msgs)
    out = tmp_path / 'old_bag'
    with bags.TransitionBagWriter(out, typestore=store) as w:
        msg = _default_message(store, bags.MSGTYPE)
        w.write(store.serialize_cdr(msg, bags.MSGTYPE), 1)
    return out


def test_a_bag_of_another_message_version_is_refused_naming_the_file_and_the_fields(tmp_path, small_bags, capsys):
    from mdecli.__main__ import main

    def edit(msgs):
        t = (msgs / 'Transition.msg').read_text().replace('string model ', 'string model_name ')
        (msgs / 'Transition.msg').write_text(t)
        c = (msgs / 'SkillCall.msg').read_text().replace('float64[] params', 'float32[] params')
        (msgs / 'SkillCall.msg').write_text(c)
    bad = _bag_of_another_version(tmp_path, edit)
    out = tmp_path / 'art'
    assert main(['train', '--bags', str(small_bags[0]), str(bad), '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and 'another definition' in err, err
    assert 'Transition: no field model' in err and 'SkillCall.params is float32[], here float64[]' in err, err
    assert not out.exists(), 'nothing is written for a refused bag'


def test_a_bag_without_the_fields_added_later_still_reads(tmp_path):
    from mde_estimators import bags

    def edit(msgs):
        lines = (msgs / 'Transition.msg').read_text().splitlines()
        keep = [ln for ln in lines if not ln.startswith(('WorldState true_', 'float64 observed', 'float64 estimated',
                                                          'bool mde_under'))]
        assert len(keep) == len(lines) - 5
        (msgs / 'Transition.msg').write_text('\n'.join(keep) + '\n')
    old = _bag_of_another_version(tmp_path, edit)
    (rec,) = bags.read_transitions([old])
    assert rec.true_state is None and math.isnan(rec.observed_deviation)


def test_a_bag_of_an_unknown_task_or_of_states_without_its_container_is_refused(tmp_path, small_bags, capsys):
    import dataclasses

    from rclpy.serialization import serialize_message

    from mde_core import ros_convert
    from mde_estimators import bags
    from mdecli.__main__ import main
    from mdecli.train import tasks_problem
    records = bags.read_transitions([small_bags[0]])
    for task, says in (('rod_on_shelf', "task 'rod_on_shelf', which this version does not know"),
                       ('rod_in_drawer', 'say rod_in_drawer but their states hold no drawer')):
        path = tmp_path / task
        wrong = [dataclasses.replace(r.transition, task=task) for r in records[:5]]
        with bags.TransitionBagWriter(path) as w:
            for i, t in enumerate(wrong):
                w.write(serialize_message(ros_convert.transition_to_msg(t)), i + 1)
        assert says in tasks_problem(bags.read_transitions([path]))
        out = tmp_path / f'art_{task}'
        assert main(['train', '--bags', str(small_bags[0]), str(path), '--out', str(out)]) == 2
        err = capsys.readouterr().err
        assert str(path) in err and says in err, err
        assert not out.exists()
    assert tasks_problem(records) == ''



def test_a_skill_that_failed_on_the_arm_is_a_training_and_test_row_unless_left_out():
    """A drop that lost its rod in transit is the model error the MDE is for: its outcome labels it.
    The authors' cutoff (d >= 0.5 m) still drops a sample; --drop-failed restores the old rule."""
    from types import SimpleNamespace

    from mdecli.train import _dataset
    records = [SimpleNamespace(transition=SimpleNamespace(skill_succeeded=ok)) for ok in (True, False, False)]
    rows = [{'skill': 'lift_and_drop', 'model': 'analytical_pick_place', 'index': i, 'applicable': True, 'd': d}
            for i, d in enumerate((0.02, 0.25, 0.7))]
    data, dropped, _ = _dataset(records, rows)
    idx, d = data[('lift_and_drop', 'analytical_pick_place')]
    assert idx.tolist() == [0, 1] and d.tolist() == [0.02, 0.25]
    assert dropped == {('lift_and_drop', 'analytical_pick_place'): 1}
    data, dropped, _ = _dataset(records, rows, keep_failed=False)
    assert data[('lift_and_drop', 'analytical_pick_place')][0].tolist() == [0] and not dropped
