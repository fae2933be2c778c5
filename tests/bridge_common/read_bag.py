"""Read a rosbag2 folder with the `rosbags` reader and print what the bridge tests check, as
JSON: per topic its type and message count (from the bag's index and by iterating), and the
decoded last message of every topic. Message types come only from the definitions embedded in
the bag (no default typestore), so this fails if they are missing or wrong."""
import json
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader


def plain(m):
    if hasattr(m, '__dataclass_fields__'):
        return {k: plain(getattr(m, k)) for k in m.__dataclass_fields__ if k != '__msgtype__'}
    if isinstance(m, (list, tuple)):
        return [plain(x) for x in m]
    if hasattr(m, 'tolist'):
        return m.tolist()
    return m


out = {'topics': {}}
with AnyReader([Path(sys.argv[1])]) as reader:
    for c in reader.connections:
        out['topics'][c.topic] = {'type': c.msgtype, 'indexed': c.msgcount, 'read': 0, 'last': None, 'last_log_ns': None}
    prev = None
    for conn, log_ns, raw in reader.messages():
        t = out['topics'][conn.topic]
        t['read'] += 1
        t['last'] = plain(reader.deserialize(raw, conn.msgtype))
        t['last_log_ns'] = log_ns
        assert prev is None or log_ns >= prev, 'messages not in time order'
        prev = log_ns
print(json.dumps(out))
