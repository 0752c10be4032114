"""Transition bags: rosbag2 directories with MCAP storage, written and read with `rosbags`.

    with TransitionBagWriter(path) as bag:      # path must not exist yet
        bag.write(serialized_transition, stamp_ns)
    records = read_transitions([path, ...])      # list[TransitionRecord]
    repair_bag(path)                             # a bag whose writer was killed: rewrite it closed

Crash safety: `rosbags` keeps a chunk in memory until it holds 1 MiB and writes the summary and
`metadata.yaml` only at close, so a killed writer would lose everything. This writer closes a chunk
after every message and flushes the file: a writer killed with SIGKILL leaves a `.mcap` with every
complete message before the one being written, no summary and no `metadata.yaml`.
`repair_bag` reads such a file record by record up to the first incomplete one and rewrites the
bag closed (rosbag2, Foxglove and the `mcap` library read it afterwards).

Errors are `BagError`s naming the file: a directory that is not a bag, a truncated or corrupt
file, a bag without `/mde/transitions`, an empty bag.

The message types come from the bag itself (its schemas), so bags recorded before a field was
added to Transition.msg still read; fields missing there read as absent.
"""
from __future__ import annotations

import hashlib
import pathlib
import shutil
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

TOPIC = '/mde/transitions'
MSGTYPE = 'mde_interfaces/msg/Transition'
INTERFACE_MSGS = ('ObjectState', 'WorldState', 'SkillCall', 'Transition')
MCAP_MAGIC = b'\x89MCAP0\r\n'


class BagError(RuntimeError):
    """A bag that cannot be read or written; the message names the file and what is wrong."""


@dataclass
class TransitionRecord:
    """One transition read from a bag: perceived (what the planner saw) and, where the bag holds
    them, the emulator's true states before and after."""
    transition: Any                  # mde_core.world.Transition
    true_state: Any = None           # WorldState or None (hardware, or a bag without the field)
    true_next_state: Any = None
    bag: str = ''
    stamp_ns: int = 0
    # the planner's monitoring of the step, where the bag holds it (NaN / False otherwise)
    observed_deviation: float = float('nan')
    estimated_deviation: float = float('nan')
    mde_underestimated: bool = False


# --- types ------------------------------------------------------------------------------------

def interface_msg_dir() -> pathlib.Path:
    """The installed mde_interfaces message definitions (ament index)."""
    from ament_index_python.packages import get_package_share_directory
    return pathlib.Path(get_package_share_directory('mde_interfaces')) / 'msg'


def interface_typestore(msg_dir: pathlib.Path | None = None):
    """A rosbags typestore with Jazzy's standard types and this project's messages."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    msg_dir = msg_dir or interface_msg_dir()
    types: dict = {}
    for name in INTERFACE_MSGS:
        types.update(get_types_from_msg((msg_dir / f'{name}.msg').read_text(), f'mde_interfaces/msg/{name}'))
    store.register(types)
    return store


# --- writing ----------------------------------------------------------------------------------

class TransitionBagWriter:
    """A rosbag2 (MCAP) bag of `/mde/transitions`, every message on disk once `write` returns."""

    def __init__(self, path: str | pathlib.Path, *, topic: str = TOPIC, msgtype: str = MSGTYPE, typestore=None,
                 extra_topics: dict[str, str] | None = None):
        """`extra_topics`: more topics (name -> message type, e.g. camera images and markers for a
        replay in Foxglove) written beside the transitions with `write(..., topic=name)`."""
        from rosbags.rosbag2 import StoragePlugin, Writer
        self.path = pathlib.Path(path)
        if self.path.exists():
            raise BagError(f'{self.path}: already exists (a bag is written into a new directory)')
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        store = typestore or interface_typestore()
        self.topic = topic
        self._conns = {topic: self._writer.add_connection(topic, msgtype, typestore=store)}
        for name, kind in (extra_topics or {}).items():
            try:
                self._conns[name] = self._writer.add_connection(name, kind, typestore=store)
            except Exception as exc:  # rosbags names the type it does not know
                raise BagError(f'{self.path}: cannot record {name} ({kind}): {exc}') from None
        self._conn = self._conns[topic]
        self.count = 0
        self.extra_count = 0
        self._flush()   # header, schema and channels on disk before the first message

    def _flush(self) -> None:
        storage = self._writer.storage  # rosbags' McapWriter
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()

    def write(self, data: bytes, stamp_ns: int, *, topic: str | None = None) -> None:
        conn = self._conns[topic or self.topic]
        self._writer.write(conn, int(stamp_ns), bytes(data))
        self._flush()
        if conn is self._conn:
            self.count += 1
        else:
            self.extra_count += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self) -> TransitionBagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_transitions(path: str | pathlib.Path, transitions: Iterable[Any], *,
                      true_states: Iterable[tuple[Any, Any]] | None = None) -> int:
    """Write mde_core.world.Transitions into a new bag (needs the built workspace: the messages
    are serialised by rclpy as a node would). `true_states`: (true state, true next state) per
    transition, stored where Transition.msg has the fields. Returns the count written."""
    from mde_core.ros_convert import state_to_msg, transition_to_msg
    from rclpy.serialization import serialize_message
    truth = list(true_states) if true_states is not None else None
    n = 0
    with TransitionBagWriter(path) as bag:
        for i, t in enumerate(transitions):
            msg = transition_to_msg(t)
            if truth is not None and hasattr(msg, 'true_state') and truth[i][0] is not None:
                msg.true_state = state_to_msg(truth[i][0])
                msg.true_next_state = state_to_msg(truth[i][1])
            bag.write(serialize_message(msg), 1_000_000_000 + n)
            n += 1
    return n


# --- reading ----------------------------------------------------------------------------------

def _mcap_files(path: pathlib.Path) -> list[pathlib.Path]:
    return sorted(path.glob('*.mcap'))


def bag_hash(paths: Sequence[str | pathlib.Path]) -> str:
    """sha256 over the bags' MCAP files (the training data's identity)."""
    h = hashlib.sha256()
    for p in sorted(pathlib.Path(x) for x in paths):
        for f in _mcap_files(p):
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def is_unclosed(path: str | pathlib.Path) -> bool:
    """A bag directory whose writer never closed it (no metadata.yaml, an .mcap without summary)."""
    p = pathlib.Path(path)
    return p.is_dir() and not (p / 'metadata.yaml').exists() and bool(_mcap_files(p))


def bag_paths(paths: Sequence[str | pathlib.Path]) -> list[pathlib.Path]:
    """The bags that `paths` name: each bag as it is, and a directory that is not a bag itself but
    holds bags (a collection over several arms: one bag per arm, `./mde collect --arms N`) as the
    bags in it, in name order."""
    out: list[pathlib.Path] = []
    for p in map(pathlib.Path, paths):
        if p.is_dir() and not (p / 'metadata.yaml').exists() and not _mcap_files(p):
            inner = sorted(d for d in p.iterdir() if d.is_dir() and ((d / 'metadata.yaml').exists() or _mcap_files(d)))
            out += inner or [p]    # neither: the reader says what is wrong with it
        else:
            out.append(p)
    return out


def read_transitions(paths: Sequence[str | pathlib.Path], *, topic: str = TOPIC) -> list[TransitionRecord]:
    """Every transition in the bags, in order. BagError naming the file on any problem."""
    out: list[TransitionRecord] = []
    for p in bag_paths(paths):
        out += _read_one(p, topic)
    return out


# fields of Transition this version reads only where they are there (added after the first bags)
OPTIONAL_FIELDS = {'Transition': {'true_state', 'true_next_state', 'observed_deviation', 'estimated_deviation',
                                  'mde_underestimated'}}


def definition_mismatch(bag_store, installed_store=None) -> str:
    """'' when the bag's message definitions (its schemas, in `bag_store`) hold every field this
    version reads with the type it reads; otherwise what differs, e.g. 'SkillCall: no field params;
    WorldState.gripper_width is float32, here float64'. Fields only the bag has are ignored."""
    installed_store = installed_store or interface_typestore()
    problems = []
    for name in INTERFACE_MSGS:
        full = f'mde_interfaces/msg/{name}'
        ours = dict(installed_store.fielddefs[full][1])
        theirs_def = bag_store.fielddefs.get(full)
        if theirs_def is None:
            problems.append(f'no {name} in the bag')
            continue
        theirs = dict(theirs_def[1])
        for field, kind in ours.items():
            if field not in theirs:
                if field not in OPTIONAL_FIELDS.get(name, set()):
                    problems.append(f'{name}: no field {field}')
            elif theirs[field] != kind:
                problems.append(f'{name}.{field} is {_kind(theirs[field])}, here {_kind(kind)}')
    return '; '.join(problems)


def _kind(desc) -> str:
    """A rosbags field descriptor as the .msg file writes it: float64, float64[], WorldState."""
    node, detail = desc
    if node.name == 'BASE':
        return str(detail[0])
    if node.name == 'NAME':
        return str(detail).rpartition('/')[2]
    inner, size = detail
    return f'{_kind(inner)}[{size or ""}]'


def _read_one(path: pathlib.Path, topic: str) -> list[TransitionRecord]:
    from mde_core.ros_convert import state_from_msg, transition_from_msg
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    if not path.exists():
        raise BagError(f'{path}: no such bag')
    if is_unclosed(path):
        raise BagError(f'{path}: the bag was never closed (its recorder was killed?): '
                       f'repair it first (mde_estimators.bags.repair_bag, or ./mde train --repair)')
    if path.is_dir() and not (path / 'metadata.yaml').exists():
        raise BagError(f'{path}: not a rosbag2 directory (no metadata.yaml)')
    for f in _mcap_files(path) if path.is_dir() else []:
        problem = _check_mcap(f)
        if problem:
            raise BagError(f'{f}: {problem}')
    records: list[TransitionRecord] = []
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            conns = [c for c in reader.connections if c.topic == topic]
            if not conns:
                have = sorted({c.topic for c in reader.connections})
                raise BagError(f'{path}: no topic {topic} in the bag (it has {have or "no topics"})')
            for conn in conns:
                if conn.msgtype != MSGTYPE:
                    raise BagError(f'{path}: {topic} carries {conn.msgtype}, not {MSGTYPE}')
            mismatch = definition_mismatch(reader.typestore)
            if mismatch:
                raise BagError(f'{path}: recorded with another definition of the transition messages '
                               f'({mismatch}): this version cannot read it; re-record it, or read it with '
                               'the version that wrote it')
            for conn, stamp, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                t = transition_from_msg(msg)
                ts = getattr(msg, 'true_state', None)
                tn = getattr(msg, 'true_next_state', None)
                records.append(TransitionRecord(
                    t, state_from_msg(ts) if ts is not None and ts.objects else None,
                    state_from_msg(tn) if tn is not None and tn.objects else None, str(path), int(stamp),
                    float(getattr(msg, 'observed_deviation', float('nan'))),
                    float(getattr(msg, 'estimated_deviation', float('nan'))),
                    bool(getattr(msg, 'mde_underestimated', False))))
    except BagError:
        raise
    except Exception as exc:  # rosbags raises several kinds for a damaged file
        raise BagError(f'{path}: cannot read the bag: {type(exc).__name__}: {exc}') from exc
    if not records:
        raise BagError(f'{path}: the bag holds no messages on {topic}')
    return records


# --- MCAP record scanning (validation and repair) ----------------------------------------------

_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_DATA_END = 1, 2, 3, 4, 5, 6, 0x0F


def _records(buf: bytes, start: int):
    """(opcode, body, end offset) of each complete record from `start`; stops at the first one
    that runs past the end of the data (yields ('truncated', offset))."""
    pos = start
    n = len(buf)
    while pos < n:
        if pos + 9 > n:
            yield 'truncated', pos
            return
        op = buf[pos]
        (length,) = struct.unpack_from('<Q', buf, pos + 1)
        end = pos + 9 + length
        if end > n:
            yield 'truncated', pos
            return
        yield op, buf[pos + 9:end], end
        pos = end


def _check_mcap(f: pathlib.Path) -> str:
    """'' when the file is a complete MCAP; what is wrong otherwise."""
    buf = f.read_bytes()
    if len(buf) == 0:
        return 'empty file'
    if not buf.startswith(MCAP_MAGIC):
        return 'not an MCAP file (bad magic)'
    if not buf.endswith(MCAP_MAGIC):
        return 'truncated MCAP file (no closing magic; repair it with mde_estimators.bags.repair_bag)'
    return ''


def _chunk_records(body: bytes) -> Iterable[tuple[int, bytes]]:
    # chunk: start u64, end u64, uncompressed size u64, crc u32, compression str, records (u64 len + data)
    pos = 28
    (clen,) = struct.unpack_from('<I', body, pos)
    compression = body[pos + 4:pos + 4 + clen].decode()
    pos += 4 + clen
    (rlen,) = struct.unpack_from('<Q', body, pos)
    data = body[pos + 8:pos + 8 + rlen]
    if compression:   # this project writes uncompressed chunks
        raise BagError(f'unsupported chunk compression {compression!r}')
    for item in _records(data, 0):
        if item[0] == 'truncated':
            raise BagError('a chunk holds a truncated record')
        yield item[0], item[1]


def _parse_str(body: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from('<I', body, pos)
    return body[pos + 4:pos + 4 + n].decode(), pos + 4 + n


def repair_bag(path: str | pathlib.Path) -> int:
    """Rewrite a bag whose writer was killed (or whose .mcap was cut short) as a closed bag with
    every complete message. Returns the number of messages kept. The damaged file is replaced."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    path = pathlib.Path(path)
    files = _mcap_files(path) if path.is_dir() else []
    if not files:
        raise BagError(f'{path}: no .mcap file to repair')
    buf = files[0].read_bytes()
    if not buf.startswith(MCAP_MAGIC):
        raise BagError(f'{files[0]}: not an MCAP file (bad magic): cannot repair')
    schemas: dict[int, tuple[str, str]] = {}
    channels: dict[int, tuple[str, int]] = {}
    messages: list[tuple[int, int, bytes]] = []

    def take(op, body) -> None:
        if op == _OP_SCHEMA:
            (sid,) = struct.unpack_from('<H', body, 0)
            name, pos = _parse_str(body, 2)
            _enc, pos = _parse_str(body, pos)
            (dlen,) = struct.unpack_from('<I', body, pos)
            schemas[sid] = (name, body[pos + 4:pos + 4 + dlen].decode())
        elif op == _OP_CHANNEL:
            cid, sid = struct.unpack_from('<HH', body, 0)
            topic, _ = _parse_str(body, 4)
            channels[cid] = (topic, sid)
        elif op == _OP_MESSAGE:
            cid, _seq, log_time, _pub = struct.unpack_from('<HIQQ', body, 0)
            messages.append((cid, log_time, body[22:]))

    for item in _records(buf, len(MCAP_MAGIC)):
        if item[0] == 'truncated':
            break
        op, body, _ = item
        if op == _OP_CHUNK:
            try:
                for cop, cbody in _chunk_records(body):
                    take(cop, cbody)
            except (BagError, struct.error, UnicodeDecodeError):
                break   # a damaged chunk: keep what came before it
        elif op in (_OP_FOOTER, _OP_DATA_END):
            break
        else:
            take(op, body)
    if not channels:
        raise BagError(f'{files[0]}: no channel survived: nothing to repair')
    store = get_typestore(Stores.ROS2_JAZZY)
    for name, text in schemas.values():
        store.register(get_types_from_msg(text, name))
    tmp = path.with_name(path.name + '.repairing')
    if tmp.exists():
        shutil.rmtree(tmp)
    writer = Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns = {cid: writer.add_connection(topic, schemas[sid][0], typestore=store)
             for cid, (topic, sid) in channels.items() if sid in schemas}
    kept = 0
    for cid, stamp, data in messages:
        if cid in conns:
            writer.write(conns[cid], stamp, data)
            kept += 1
    writer.close()
    # swap: the repaired bag takes the original's name (its .mcap named after the directory)
    old = path.with_name(path.name + '.unclosed')
    if old.exists():
        shutil.rmtree(old)
    path.rename(old)
    tmp.rename(path)
    (path / f'{tmp.name}.mcap').rename(path / f'{path.name}.mcap')
    meta = (path / 'metadata.yaml').read_text().replace(f'{tmp.name}.mcap', f'{path.name}.mcap')
    (path / 'metadata.yaml').write_text(meta)
    shutil.rmtree(old)
    return kept

