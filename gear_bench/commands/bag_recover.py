"""`gear-bench bag-recover BAG`: make a bag whose recorder was killed readable again.

The recorder flushes every ``flush_period_s`` (<= 1 s): mcap chunks are closed
and written, sqlite3 transactions committed. After a SIGKILL the bag lacks
metadata.yaml (and an mcap file its summary and footer). This command copies
every complete message into a fresh bag with the same name, rebuilds
metadata.yaml (custom_data keeps the truth marking and records the recovery),
and keeps the damaged file next to it as ``<file>.damaged``.

A storage file damaged anywhere (``--force`` when metadata.yaml exists): an
mcap chunk that does not parse, decompress or pass its CRC is lost and
reading goes on at the next chunk (found from the summary's chunk index, or
by scanning for the next self-consistent chunk header); a message that does
not deserialize, or a block that breaks the framing of gear_model/bench/blocks.py,
is dropped. What was lost is printed and recorded in the bag's custom_data
(``gear_bench.recovered``); the bag reader then reports the missing blocks as
``seq`` gaps, and no operating condition spans them.
"""
import io
import json
import os
import shutil
import socket
import sqlite3
import struct
import sys
import time

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, ChunkIndex, Message, Schema
from mcap.stream_reader import breakup_chunk
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_typestore

from gear_bench.bags import recording
from gear_bench.bags.reader import BLOCK_TYPE
from gear_model.bench import blocks


#: a sidecar younger than this [s] means a live recorder (it is rewritten at every <= 1 s flush), when
#: it was written on another host (on this one the recorder's pid in the sidecar is checked)
LIVE_S = 3.0


class RecoverError(RuntimeError):
    """The bag cannot be recovered; the message says why."""


def add_arguments(p):
    p.add_argument('bag', metavar='BAG', help='bag directory written by the recorder')
    p.add_argument('--force', action='store_true',
                   help='rebuild even if metadata.yaml exists (closed cleanly) or the recorder looks alive')


def _type_hash(msgtype, sidecar_topic, typestore):
    """rihs01 of a type: from the sidecar, else from the rosbags typestore."""
    if sidecar_topic and sidecar_topic.get('type_hash'):
        return sidecar_topic['type_hash']
    try:
        return typestore.hash_rihs01(msgtype)
    except KeyError:
        raise RecoverError('type %s: no type hash in the sidecar and not a standard type' % msgtype) from None


_MAGIC = b'\x89MCAP0\r\n'
_HEADER = struct.Struct('<BQ')          # opcode, record length
_FOOTER_BYTES = 1 + 8 + 20              # footer record: summary start, summary offset start, crc
_CHUNK_FIXED = 8 + 8 + 8 + 4            # message start/end time, uncompressed size, crc


def _parse(record_bytes, cls):
    """Parse one top-level record (without its opcode and length) of type ``cls``."""
    return cls.read(ReadDataStream(io.BytesIO(record_bytes)))


def _chunk_plausible(data, offset):
    """True if a chunk record header at ``offset`` is self-consistent (resync after damage)."""
    if offset + 9 + _CHUNK_FIXED + 4 > len(data) or data[offset] != Opcode.CHUNK:
        return False
    _, length = _HEADER.unpack_from(data, offset)
    body = offset + 9
    if body + length > len(data):
        return False
    name_length = struct.unpack_from('<I', data, body + _CHUNK_FIXED)[0]
    sized = body + _CHUNK_FIXED + 4 + name_length
    if name_length > 16 or sized + 8 > body + length:
        return False
    return sized + 8 + struct.unpack_from('<Q', data, sized)[0] == body + length


def _next_chunk(data, start):
    """Offset of the next self-consistent chunk header at or after ``start``, or None."""
    offset = data.find(bytes([Opcode.CHUNK]), start)
    while offset != -1:
        if _chunk_plausible(data, offset):
            return offset
        offset = data.find(bytes([Opcode.CHUNK]), offset + 1)
    return None


def _summary_chunk_offsets(data):
    """Offsets of every chunk from the summary's chunk index, or None (no valid footer)."""
    if len(data) < 2 * len(_MAGIC) + _FOOTER_BYTES or data[-len(_MAGIC):] != _MAGIC:
        return None
    footer = len(data) - len(_MAGIC) - _FOOTER_BYTES
    opcode, length = _HEADER.unpack_from(data, footer)
    if opcode != Opcode.FOOTER or length != 20:
        return None
    summary_start = struct.unpack_from('<Q', data, footer + 9)[0]
    if not 0 < summary_start < footer:
        return None
    offsets, offset = [], summary_start
    while offset + 9 <= footer:
        opcode, length = _HEADER.unpack_from(data, offset)
        if opcode == Opcode.CHUNK_INDEX:
            offsets.append(_parse(data[offset + 9:offset + 9 + length], ChunkIndex).chunk_start_offset)
        offset += 9 + length
    return sorted(offsets)


def _mcap_records(data):
    """Top-level records of a possibly truncated or damaged mcap file.

    Yields ('record', opcode, bytes) and ('lost', offset, reason); returns the
    reason reading stopped. A chunk that does not parse is lost and reading
    goes on at the next chunk (from the summary's chunk index, or by
    scanning for the next self-consistent chunk header).
    """
    offset, damaged = len(_MAGIC), False
    if data[:len(_MAGIC)] != _MAGIC:
        yield ('lost', 0, 'no mcap magic at the start')
        damaged = True
    chunk_offsets = _summary_chunk_offsets(data)
    while offset + 9 <= len(data):
        opcode, length = _HEADER.unpack_from(data, offset)
        valid = opcode in _KNOWN_OPCODES and offset + 9 + length <= len(data)
        if not valid:
            following = [o for o in (chunk_offsets or ()) if o > offset]
            resync = following[0] if following else _next_chunk(data, offset + 1)
            if resync is None:
                return 'damaged or truncated at byte %d of %d (no readable chunk after it)' % (offset, len(data)) \
                    if damaged or opcode not in _KNOWN_OPCODES else \
                    'truncated at byte %d of %d (a partial record)' % (offset, len(data))
            yield ('lost', offset, 'unreadable bytes %d-%d' % (offset, resync))
            offset, damaged = resync, True
            continue
        if opcode == Opcode.DATA_END:
            return 'damaged, readable chunks kept' if damaged else 'complete'
        yield ('record', opcode, data[offset + 9:offset + 9 + length])
        offset += 9 + length
    return 'truncated at byte %d of %d' % (offset, len(data))


_KNOWN_OPCODES = {int(o) for o in Opcode}


def _mcap_messages(path):
    """Yield ('conn', topic, type, msgdef, qos_yaml), ('msg', topic, ts_ns, data) and
    ('lost', description) from a possibly truncated or damaged mcap file; return the reason
    reading stopped."""
    with open(path, 'rb') as f:
        data = f.read()
    schemas, channels = {}, {}
    walker = _mcap_records(data)

    def channel_or_schema(rec):
        if isinstance(rec, Schema):
            schemas.setdefault(rec.id, rec)
        elif isinstance(rec, Channel) and rec.id not in channels and rec.schema_id in schemas:
            channels[rec.id] = rec
            s = schemas[rec.schema_id]
            return ('conn', rec.topic, s.name, s.data.decode(), rec.metadata.get('offered_qos_profiles', ''))
        return None

    while True:
        try:
            kind, first, body = next(walker)
        except StopIteration as stop:
            return stop.value
        if kind == 'lost':
            yield ('lost', body)
            continue
        if first in (Opcode.SCHEMA, Opcode.CHANNEL):
            conn = channel_or_schema(_parse(body, Schema if first == Opcode.SCHEMA else Channel))
            if conn:
                yield conn
        elif first == Opcode.MESSAGE:
            rec = Message.read(ReadDataStream(io.BytesIO(body)), len(body))
            if rec.channel_id in channels:
                yield ('msg', channels[rec.channel_id].topic, rec.log_time, rec.data)
        elif first == Opcode.CHUNK:
            try:
                chunk = _parse(body, Chunk)
                records = breakup_chunk(chunk, validate_crc=True)
            except Exception as exc:  # damaged bytes inside: any parse or decompression error
                yield ('lost', 'a chunk (%s: %s)' % (type(exc).__name__, exc))
                continue
            for rec in records:
                conn = channel_or_schema(rec)
                if conn:
                    yield conn
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    yield ('msg', channels[rec.channel_id].topic, rec.log_time, rec.data)


def _sqlite_messages(path):
    """Same as :func:`_mcap_messages` for a sqlite3 bag (committed rows only)."""
    con = sqlite3.connect(path)  # rolls back an uncommitted transaction (hot journal)
    try:
        defs = dict(con.execute('SELECT topic_type, encoded_message_definition FROM message_definitions'))
        topics = {}
        for tid, name, msgtype, qos in con.execute(
                'SELECT id, name, type, offered_qos_profiles FROM topics ORDER BY id'):
            topics[tid] = name
            yield ('conn', name, msgtype, defs.get(msgtype, ''), qos)
        for tid, ts, data in con.execute('SELECT topic_id, timestamp, data FROM messages ORDER BY id'):
            yield ('msg', topics[tid], ts, data)
    finally:
        con.close()
    return 'complete'


def _decodable(data, msgtype, typestore):
    """True if a message deserializes (and, for a block, follows the framing of gear_model/bench/blocks.py)."""
    try:
        msg = typestore.deserialize_cdr(data, msgtype)
        if msgtype == BLOCK_TYPE:
            blocks.decode([(d.label, d.size, d.stride) for d in msg.layout.dim], msg.data)
    except Exception:  # damaged bytes: any decoding error
        return False
    return True


def _recorder_alive(side_path):
    """Why the bag's recorder looks alive ('' if not): its process on this host, else a fresh sidecar."""
    if not os.path.exists(side_path):
        return ''
    owner = (recording.read_sidecar(os.path.dirname(side_path)) or {}).get('recorder') or {}
    if owner.get('host') == socket.gethostname() and owner.get('pid'):
        try:
            with open('/proc/%d/cmdline' % int(owner['pid']), 'rb') as f:
                alive = b'recorder' in f.read()
        except OSError:
            alive = False
        return 'process %d is running' % owner['pid'] if alive else ''
    age = time.time() - os.path.getmtime(side_path)
    return 'its sidecar was updated %.1f s ago' % age if age < LIVE_S else ''


def _free_name(path):
    """``path``, or ``path.1``, ``path.2`` ... if it exists (never overwrite an earlier original)."""
    n, candidate = 0, path
    while os.path.exists(candidate):
        n += 1
        candidate = '%s.%d' % (path, n)
    return candidate


def recover(bag, force=False):
    """Rebuild ``bag`` in place; return {'counts': {topic: n}, 'stopped': reason, 'storage': s}."""
    bag = os.path.abspath(bag.rstrip('/'))
    if not os.path.isdir(bag):
        raise RecoverError('BAG=%s is not a directory; give the bag directory the recorder created' % bag)
    if os.path.exists(os.path.join(bag, 'metadata.yaml')) and not force:
        raise RecoverError('%s has metadata.yaml: it was closed cleanly (use --force to rebuild anyway)' % bag)
    side_path = os.path.join(bag, recording.SIDECAR)
    live = _recorder_alive(side_path)
    if not force and live:
        raise RecoverError('%s: its recorder seems to be still running (%s): stop it first, or use --force'
                           % (bag, live))
    name = os.path.basename(bag)
    found = sorted(f for f in os.listdir(bag) if f.endswith(('.mcap', '.db3')))
    if len(found) != 1:
        raise RecoverError('%s holds %s: expected exactly one .mcap or .db3 storage file'
                           % (bag, ', '.join(found) or 'no .mcap or .db3 file'))
    source = os.path.join(bag, found[0])
    storage = 'mcap' if source.endswith('.mcap') else 'sqlite3'
    sidecar = recording.read_sidecar(bag) or {}
    side_topics = sidecar.get('topics') or {}
    namespace = (sidecar.get('namespace') or '/bench').rstrip('/')
    typestore = get_typestore(Stores.ROS2_KILTED)
    work = os.path.join(os.path.dirname(bag), '.%s.recover-%d' % (name, os.getpid()))
    os.makedirs(work)
    counts, conns, lost, undecodable = {}, {}, [], {}
    try:
        writer = Writer(os.path.join(work, name), version=9,
                        storage_plugin=StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3)
        writer.open()
        gen = (_mcap_messages if storage == 'mcap' else _sqlite_messages)(source)
        while True:
            try:
                item = next(gen)
            except StopIteration as stop:
                stopped = stop.value
                break
            if item[0] == 'lost':
                lost.append(item[1])
            elif item[0] == 'conn':
                _, topic, msgtype, msgdef, qos = item
                conns[topic] = writer.add_connection(
                    topic, msgtype, msgdef=msgdef,
                    rihs01=_type_hash(msgtype, side_topics.get(topic), typestore),
                    offered_qos_profiles=parse_qos(qos))
                counts[topic] = 0
            else:
                _, topic, ts, data = item
                if not _decodable(data, conns[topic].msgtype, typestore):
                    undecodable[topic] = undecodable.get(topic, 0) + 1
                    continue
                writer.write(conns[topic], ts, data)
                counts[topic] += 1
        truth = sorted(recording.truth_topics({}, sidecar) |
                       {t for t in counts if t.startswith(namespace + '/truth/')})
        writer.set_custom_data(recording.TRUTH_KEY, ','.join(truth))
        writer.set_custom_data(recording.COUNTS_KEY, json.dumps(
            {t: {'recovered': n, 'received_at_last_flush': (side_topics.get(t) or {}).get('received'),
                 'truth': t in truth} for t, n in sorted(counts.items())}, sort_keys=True))
        writer.set_custom_data('gear_bench.recovered', json.dumps(
            {'stopped': stopped, 'lost': lost, 'undecodable_messages': undecodable}, sort_keys=True))
        writer.close()
        os.replace(source, _free_name(source + '.damaged'))
        for f in os.listdir(os.path.join(work, name)):
            os.replace(os.path.join(work, name, f), os.path.join(bag, f))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    sidecar.update(state='recovered', storage=storage)
    recording.write_sidecar(bag, sidecar)
    return {'counts': counts, 'stopped': stopped, 'storage': storage, 'lost': lost, 'undecodable': undecodable}


def run(args):
    try:
        res = recover(args.bag, force=args.force)
    except RecoverError as exc:
        print('bag-recover: %s' % exc, file=sys.stderr)
        return 1
    print('recovered %s (%s, source %s; damaged file kept as *.damaged)' % (
        args.bag, res['storage'], res['stopped']))
    for what in res['lost']:
        print('  lost: %s' % what)
    for topic, n in sorted(res['undecodable'].items()):
        print('  dropped %d undecodable message(s) of %s' % (n, topic))
    for topic, n in sorted(res['counts'].items()):
        print('  %-40s %8d messages' % (topic, n))
    return 0
