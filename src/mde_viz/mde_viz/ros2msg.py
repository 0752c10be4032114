"""ROS 2 message definitions as one text (`ros2msg` schema encoding), for Foxglove and MCAP.

A type's schema is its own .msg text followed by every type it uses, each once, after a line of 80
`=` and `MSG: pkg/Name`: the format rosbag2 writes into MCAP files and Foxglove reads to decode
CDR. The .msg files are the installed ones (`share/<pkg>/msg/<Name>.msg` under the ament prefixes),
so the schema is exactly what the running graph was built from. Plain Python.
"""
from __future__ import annotations

import os
import pathlib
import re
from collections.abc import Iterable

SEPARATOR = '=' * 80
PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32',
              'int64', 'uint64', 'string', 'wstring'}
_BOUND = re.compile(r'(<=\d+)?(\[[^\]]*\])?$')


class SchemaError(LookupError):
    """A type whose definition is not installed (or not a message)."""


def ament_prefixes() -> list[pathlib.Path]:
    return [pathlib.Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]


def normalise(type_name: str) -> tuple[str, str]:
    """'pkg/msg/Name', 'pkg/action/Name_Feedback...' or 'pkg/Name' -> ('pkg', 'Name')."""
    parts = type_name.strip().split('/')
    if len(parts) == 3 and parts[1] in ('msg', 'action'):
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise SchemaError(f'{type_name!r} is not a message type name (pkg/msg/Name)')


# the messages rosidl derives from an .action file: Name_Goal, Name_Result, Name_Feedback are its three
# sections; Name_FeedbackMessage (what the feedback topic carries) wraps the feedback with the goal id
_ACTION_PART = re.compile(r'^(?P<action>\w+)_(?P<part>Goal|Result|Feedback|FeedbackMessage)$')


def msg_text(package: str, name: str, prefixes: Iterable[pathlib.Path] | None = None) -> str:
    prefixes = list(ament_prefixes() if prefixes is None else prefixes)
    for prefix in prefixes:
        f = pathlib.Path(prefix) / 'share' / package / 'msg' / f'{name}.msg'
        if f.is_file():
            return f.read_text()
    m = _ACTION_PART.match(name)
    if m:
        for prefix in prefixes:
            f = pathlib.Path(prefix) / 'share' / package / 'action' / f'{m["action"]}.action'
            if f.is_file():
                if m['part'] == 'FeedbackMessage':
                    return f'unique_identifier_msgs/UUID goal_id\n{package}/{m["action"]}_Feedback feedback\n'
                sections = re.split(r'^---\s*$', f.read_text(), flags=re.M)
                return sections[('Goal', 'Result', 'Feedback').index(m['part'])].strip('\n') + '\n'
    raise SchemaError(f'no definition of {package}/msg/{name} under the ament prefixes (is the package built?)')


def field_types(text: str, package: str) -> list[tuple[str, str]]:
    """The non-primitive types a .msg text uses, as (pkg, Name), in order of appearance."""
    out = []
    for raw in text.splitlines():
        line = raw.split('#', 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2:
            continue
        if '=' in parts[1] or (len(parts) > 2 and parts[2].startswith('=')):
            continue   # a constant: always primitive
        base = _BOUND.sub('', parts[0])
        if base in PRIMITIVES:
            continue
        if '/' in base:
            out.append(normalise(base))
        elif base == 'Header':
            out.append(('std_msgs', 'Header'))
        else:
            out.append((package, base))
    return out


def schema_text(type_name: str, prefixes: Iterable[pathlib.Path] | None = None) -> str:
    """The full ros2msg schema of a message type: its definition, then each dependency once."""
    prefixes = list(ament_prefixes() if prefixes is None else prefixes)
    package, name = normalise(type_name)
    main = msg_text(package, name, prefixes)
    parts = [main.rstrip('\n')]
    seen = {(package, name)}
    todo = field_types(main, package)
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = msg_text(dep[0], dep[1], prefixes)
        parts.append(f'{SEPARATOR}\nMSG: {dep[0]}/{dep[1]}\n{text.rstrip(chr(10))}')
        todo.extend(field_types(text, dep[0]))
    return '\n'.join(parts) + '\n'
