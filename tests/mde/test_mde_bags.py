"""Transition bags: written as rosbag2 (MCAP) directories that rosbags and the mcap library read;
a writer killed with SIGKILL leaves every message before the one being written, which
`repair_bag` turns into a closed bag; damaged or wrong bags are errors that name the file."""
import os
import shutil
import signal
import subprocess
import sys
import textwrap

import pytest
from mde_estimators.bags import BagError

from mde_estimators import bags


def _count_with_mcap(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    (f,) = path.glob('*.mcap')
    with open(f, 'rb') as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        msgs = [m for _, _, _, m in reader.iter_decoded_messages(topics=['/mde/transitions'])]
    return msgs


def test_roundtrip_keeps_every_transition(small_bags, tmp_path):
    recs = bags.read_transitions([small_bags[1]])
    out = tmp_path / 'copy'
    assert bags.write_transitions(out, [r.transition for r in recs]) == len(recs) == 40
    again = bags.read_transitions([out])
    for a, b in zip(recs, again):
        assert a.transition.skill.skill == b.transition.skill.skill
        assert (a.transition.next_state.ee_position == b.transition.next_state.ee_position).all()
        assert a.transition.episode_id == b.transition.episode_id and a.transition.step == b.transition.step
    msgs = _count_with_mcap(out)
    assert len(msgs) == 40 and msgs[0].skill.skill == recs[0].transition.skill.skill
    assert 'storage_identifier: mcap' in (out / 'metadata.yaml').read_text()


_KILLED_WRITER = textwrap.dedent('''
    import os, signal, sys
    from mde_estimators import bags
    recs = bags.read_transitions([sys.argv[1]])[:int(sys.argv[3])]
    from rclpy.serialization import serialize_message
    from mde_core.ros_convert import transition_to_msg
    w = bags.TransitionBagWriter(sys.argv[2])
    for i, r in enumerate(recs):
        w.write(serialize_message(transition_to_msg(r.transition)), 10**9 + i)
    os.kill(os.getpid(), signal.SIGKILL)
''')


def test_a_writer_killed_with_sigkill_loses_nothing_written_and_repair_closes_the_bag(small_bags, tmp_path):
    out = tmp_path / 'killed'
    p = subprocess.run([sys.executable, '-c', _KILLED_WRITER, str(small_bags[1]), str(out), '7'])
    assert p.returncode == -signal.SIGKILL
    assert bags.is_unclosed(out)
    with pytest.raises(BagError, match=f'{out}: the bag was never closed'):
        bags.read_transitions([out])
    assert bags.repair_bag(out) == 7
    assert not bags.is_unclosed(out)
    assert len(bags.read_transitions([out])) == 7
    assert len(_count_with_mcap(out)) == 7
    assert not list(tmp_path.glob('killed.*'))     # no leftovers beside it


def test_repair_keeps_the_messages_before_a_cut_in_the_middle_of_one(small_bags, tmp_path):
    out = tmp_path / 'cut'
    subprocess.run([sys.executable, '-c', _KILLED_WRITER, str(small_bags[1]), str(out), '5'])
    f = out / 'cut.mcap'
    data = f.read_bytes()
    f.write_bytes(data[:-300])     # the last message's record, cut short
    assert bags.repair_bag(out) == 4
    assert len(bags.read_transitions([out])) == 4


def test_a_truncated_closed_bag_is_an_error_naming_the_file(small_bags, tmp_path):
    out = tmp_path / 'trunc'
    shutil.copytree(small_bags[1], out)
    (f,) = out.glob('*.mcap')
    f.write_bytes(f.read_bytes()[: f.stat().st_size * 2 // 3])
    with pytest.raises(BagError, match=f'{f}: truncated MCAP file'):
        bags.read_transitions([out])


def test_a_corrupt_bag_is_an_error_naming_the_file(small_bags, tmp_path):
    out = tmp_path / 'corrupt'
    shutil.copytree(small_bags[1], out)
    (f,) = out.glob('*.mcap')
    data = bytearray(f.read_bytes())
    data[8:8 + 2000] = os.urandom(2000)      # the header and the first records
    f.write_bytes(bytes(data))
    with pytest.raises(BagError, match=f'{out}: cannot read the bag'):
        bags.read_transitions([out])
    f.write_bytes(b'not an mcap at all' * 10)
    with pytest.raises(BagError, match=f'{f}: not an MCAP file'):
        bags.read_transitions([out])


def test_an_empty_bag_and_a_bag_without_the_topic(tmp_path):
    empty = tmp_path / 'empty'
    bags.TransitionBagWriter(empty).close()
    with pytest.raises(BagError, match=f'{empty}: the bag holds no messages on /mde/transitions'):
        bags.read_transitions([empty])

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    other = tmp_path / 'chatter'
    with Writer(other, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/chatter', 'std_msgs/msg/String', typestore=store)
        String = store.types['std_msgs/msg/String']
        w.write(conn, 1, store.serialize_cdr(String(data='hi'), 'std_msgs/msg/String'))
    with pytest.raises(BagError, match=rf"{other}: no topic /mde/transitions in the bag \(it has \['/chatter'\]\)"):
        bags.read_transitions([other])


def test_not_a_bag(tmp_path):
    (tmp_path / 'x').mkdir()
    (tmp_path / 'x' / 'notes.txt').write_text('hello')
    with pytest.raises(BagError, match='not a rosbag2 directory'):
        bags.read_transitions([tmp_path / 'x'])
    with pytest.raises(BagError, match='no such bag'):
        bags.read_transitions([tmp_path / 'missing'])
