"""Recovering the bag of a killed recording: ``og-bag-repair`` (``og-report``: into a copy).

A recorder killed with SIGKILL (or a power cut, or a full disk) never writes the MCAP
summary and footer nor ``metadata.yaml``, so neither rosbags, nor ``mcap``'s seeking
reader, nor ``og-report`` open the bag. :class:`og_planner.bag.writer.BagWriter` makes sure the
storage file is a valid MCAP *data section* at any moment — the header at once, then a
complete chunk (with its message indexes) at least every ``flush_interval`` s, flushed and
fsynced — so a killed recording keeps everything up to the last flush and at most
one cut-off record at the end. :func:`recover_bag` turns that back into a finished
rosbag2 bag:

1. The storage file is read front to back, record by record (no summary, no seeking):
   each record's opcode and length are checked before its body is read, the body is
   decoded with ``mcap``'s record classes (a chunk with
   :func:`mcap.stream_reader.breakup_chunk`). A record is only used once it was read
   completely — a chunk with all its bytes — so the messages it gives are intact; reading
   stops at the first record that is cut off, damaged or impossible (zeros, an unknown
   opcode, a length beyond the end of the file; its byte offset and the reason are
   reported). A bad file is thus refused after one record, whatever its size (a 1 GiB
   file of zeros after the magic: at once, ``bench/bench_bad_bags.py``).
2. Every schema, channel and message is written again, in file order, with
   :class:`og_planner.bag.writer.BagWriter` (rosbags): the embedded definitions, RIHS01 hashes
   recomputed from them (what the recorder stored), the offered QoS profiles of the
   channel metadata, the original receive times and CDR bytes. Closing it writes the
   MCAP summary, footer and the rosbag2 metadata record, and ``metadata.yaml``
   (version 9) exactly as a clean stop does, plus ``custom_data``
   (:data:`og_planner.bag.reader.RECOVERED_KEY`) saying that and how the bag was recovered.
3. Nothing is destroyed: the new bag is built in a hidden temporary directory next to
   the target and moved into place by ``rename`` only when complete. In place (the
   default) the unfinished original directory is first renamed to ``<bag>.unfinished``
   (``<bag>.unfinished-2``, ... when taken); with ``output`` the original is not touched.
   An unfinished bag without one complete message and with bytes that are not complete
   records (e.g. a 0-byte storage file, zeros after the magic, a first chunk cut off)
   raises :class:`~og_planner.bag.errors.BagError` (``kind='unrecoverable'``) and leaves no
   file behind; so does a bag whose storage file is still locked by a live recorder
   (``kind='busy'``). A recording killed before its first flush — the MCAP header and
   nothing after it — is recovered as the empty bag it is.

Known limits: MCAP storage only (a killed sqlite3 recording is not recovered); a topic
whose channel record was still in the unflushed chunk is missing from the repaired bag;
messages in the last (unflushed) interval before the kill are lost.
"""
from __future__ import annotations

import argparse
import fcntl
import os
import shutil
import sys
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple

from mcap.data_stream import ReadDataStream
from mcap.exceptions import InvalidMagic
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import MCAP0_MAGIC
from rosbags.rosbag2 import ReaderError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg
from rosbags.typesys import get_typestore

from og_planner.bag.errors import BagError
from og_planner.bag.reader import RECOVERED_KEY, bag_info, check_bag, storage_files
from og_planner.bag.writer import BagWriter
from og_planner.cli_errors import fail

__all__ = ['RecoveryResult', 'main', 'needs_recovery', 'recover_bag']

#: Suffix of the directory the unfinished original is moved to by an in-place repair.
ORIGINAL_SUFFIX = '.unfinished'


@dataclass(frozen=True)
class RecoveryResult:
    """What :func:`recover_bag` did.

    Attributes
    ----------
    path:
        The repaired (finished) bag.
    original:
        Where the unfinished original is now (moved aside in place, else unchanged).
    messages:
        Messages recovered.
    topics:
        ``{topic: messages}`` (topics with a channel record but no message included).
    storage_bytes:
        Size of the original storage file.
    dropped_bytes:
        Bytes after the last complete record (a cut-off chunk or record; 0 when the file
        ended at a record boundary).
    stopped:
        Why reading stopped (``'end of file'`` or the error at the cut-off record).
    skipped:
        Notes on what could not be carried over (e.g. a channel with an unknown schema).
    """

    path: Path
    original: Path
    messages: int
    topics: Dict[str, int]
    storage_bytes: int
    dropped_bytes: int
    stopped: str
    skipped: List[str] = field(default_factory=list)

    def summary(self, where: Optional[str] = None) -> str:
        """One sentence for logs and reports.

        ``where`` says where the repaired bag is; default: ``repaired bag <path>`` and where
        the original is.
        """
        moved = ('the unfinished original was kept at'
                 if self.original != self.path else 'the original was')
        where = where or f'repaired bag {self.path}, {moved} {self.original}'
        return (f'unfinished bag (recording not closed, e.g. killed): recovered '
                f'{self.messages} messages on {len(self.topics)} '
                f'topic{"s" if len(self.topics) != 1 else ""} from the complete '
                f'chunks of {self.storage_bytes} bytes ({self.dropped_bytes} bytes after '
                f'the last complete record dropped: {self.stopped}); {where}'
                + (f'; skipped: {"; ".join(self.skipped)}' if self.skipped else ''))


def _mcap_storage(bag: Path) -> Path:
    storages = storage_files(bag) if bag.is_dir() else []
    mcaps = [p for p in storages if p.suffix == '.mcap']
    if len(storages) != 1 or len(mcaps) != 1:
        raise BagError(f'cannot recover {bag}: expected a bag directory with one .mcap '
                       f'storage file, found {", ".join(p.name for p in storages) or "none"} '
                       '(only MCAP recordings are recovered)', kind='unrecoverable',
                       path=bag)
    return mcaps[0]


def needs_recovery(path: os.PathLike) -> bool:
    """Tell whether ``path`` is a bag directory whose MCAP recording was not finished.

    Such a bag is repairable.

    That is: :func:`og_planner.bag.reader.bag_info` would fail with ``kind`` ``'unfinished'``
    (no ``metadata.yaml``) or ``'truncated'`` (no MCAP footer), and the directory holds one
    ``.mcap`` file. Other failures (missing, foreign, ...) are left to the reader.
    """
    bag = Path(path)
    try:
        check_bag(bag)
    except BagError as err:
        if err.kind not in ('unfinished', 'truncated') or not bag.is_dir():
            return False
        storages = storage_files(bag)
        return len(storages) == 1 and storages[0].suffix == '.mcap'
    return False


def _register(store, schema: Schema) -> None:
    text = schema.data.decode('utf-8')
    if schema.encoding == 'ros2msg':
        types = get_types_from_msg(text, schema.name)
    elif schema.encoding == 'ros2idl':
        types = get_types_from_idl(text)
    else:
        raise BagError(f'schema {schema.name}: encoding {schema.encoding!r} is not ros2msg '
                       'or ros2idl', kind='corrupt')
    store.register({k: v for k, v in types.items() if k not in store.fielddefs})


#: The opcodes of the MCAP specification (records after the magic); 0x00 is reserved, 0x80
#: and up are private records (skipped). Any other opcode is an impossible record.
_OPCODES = frozenset(int(op) for op in Opcode)
_PRIVATE_OPCODES = 0x80
#: Opcode byte + record length (uint64), the frame of every MCAP record.
_FRAME = 9


class _StopError(Exception):
    """Reading stops at a record that is cut off or impossible; ``str`` says which and where."""


def _parse(opcode: int, body: bytes) -> List[Any]:
    """Return the records of one complete top-level record (a chunk's records, decoded)."""
    stream = ReadDataStream(BytesIO(body))
    if opcode == Opcode.MESSAGE:
        return [Message.read(stream, len(body))]
    if opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
        return [(Schema if opcode == Opcode.SCHEMA else Channel).read(stream)]
    if opcode == Opcode.CHUNK:
        return breakup_chunk(Chunk.read(stream))
    return []  # header, message indexes, summary records: nothing to carry over


def _complete_records(handle: Any, size: int) -> Iterator[Tuple[int, List[Any]]]:
    """Yield ``(end, records)`` per complete top-level record of an MCAP stream.

    ``end`` is the byte offset after the record; ``records`` the schemas, channels and
    messages it holds (a chunk's, decoded). The first yield is the header record's. Stops
    after the footer (and the closing magic), at the end of the file, or raises
    :class:`_StopError` at the first record that cannot be one: a magic or header that is
    missing or cut off, zeros (opcode 0x00, e.g. space allocated but never written), an
    unknown opcode, a length beyond the end of the file (cut off), or a body that does not
    decode. The length check comes before any read, so a bad file costs one record's
    frame, whatever its size.
    """
    magic = handle.read(len(MCAP0_MAGIC))
    if not magic:
        raise _StopError('the file is empty: nothing was ever written to the disk')
    if magic != MCAP0_MAGIC[:len(magic)]:
        raise _StopError(_reason(InvalidMagic(tuple(magic)), 0))
    offset = len(magic)
    while True:
        frame = handle.read(_FRAME)
        if not frame and offset > len(MCAP0_MAGIC):
            return  # the file ends after the last complete record
        header = offset == len(MCAP0_MAGIC)
        if len(frame) < _FRAME:
            if header:
                raise _StopError(f'the file ends inside the MCAP magic and header ({size} bytes)')
            raise _StopError(f'a record cut off at byte {offset}')
        opcode, length = frame[0], int.from_bytes(frame[1:], 'little')
        if frame == bytes(_FRAME):
            raise _StopError(f'zeros at byte {offset} where an MCAP record should start (space '
                        'allocated but never written)')
        if opcode not in _OPCODES and opcode < _PRIVATE_OPCODES:
            raise _StopError(f'impossible record at byte {offset}: opcode 0x{opcode:02x}')
        if header and opcode != Opcode.HEADER:
            raise _StopError(f'no MCAP header record after the magic (opcode 0x{opcode:02x} at '
                        f'byte {offset})')
        if length > size - offset - _FRAME:
            if header:
                raise _StopError(f'the file ends inside the MCAP magic and header ({size} bytes)')
            raise _StopError(f'a record cut off at byte {offset} ({length} bytes announced, '
                        f'{size - offset - _FRAME} left)')
        body = handle.read(length)
        if len(body) < length:  # the file shrank meanwhile
            raise _StopError(f'a record cut off at byte {offset}')
        try:
            records = [] if opcode >= _PRIVATE_OPCODES else _parse(opcode, body)
        except Exception as err:  # McapError, struct.error, zstd, ... in a damaged record
            raise _StopError(_reason(err, offset)) from None
        offset += _FRAME + length
        if opcode == Opcode.FOOTER:  # a finished MCAP file: its closing magic, then the end
            offset += len(handle.read(len(MCAP0_MAGIC)))
            yield offset, records
            raise _StopError('end of file')
        yield offset, records


def _copy_records(storage: Path, writer: BagWriter) -> RecoveryResult:
    """Copy ``storage``'s complete records into ``writer``; the counts and the stop.

    Records are read front to back by :func:`_complete_records`; ``dropped_bytes`` of the
    result counts every byte after the last complete record (the whole file when even the
    header is not complete).
    """
    store = writer.typestore
    schemas: Dict[int, Schema] = {}
    topics: Dict[int, str] = {}
    counts: Dict[str, int] = {}
    skipped: List[str] = []
    messages = 0
    good_end = 0
    stopped = 'the file ends after the last complete record'
    with storage.open('rb') as handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            raise BagError(f'bag {storage.parent} is still being recorded (a running '
                           f'recorder holds the lock on {storage.name}); stop it first',
                           kind='busy', path=storage.parent) from None
        size = os.fstat(handle.fileno()).st_size
        try:
            for good_end, records in _complete_records(handle, size):
                for record in records:
                    messages += _copy_record(record, store, writer, schemas, topics, counts,
                                             skipped)
        except _StopError as stop:
            stopped = str(stop)
    return RecoveryResult(writer.path, storage.parent, messages, counts, size,
                          max(0, size - good_end), stopped, skipped[:10])


def _copy_record(record: Any, store: Any, writer: BagWriter, schemas: Dict[int, Schema],
                 topics: Dict[int, str], counts: Dict[str, int], skipped: List[str]) -> int:
    """Carry one schema, channel or message over to ``writer``; 1 for a message written."""
    if isinstance(record, Schema):
        schemas[record.id] = record
    elif isinstance(record, Channel):
        if record.id in topics:
            return 0
        schema = schemas.get(record.schema_id)
        if schema is None or record.message_encoding != 'cdr':
            skipped.append(f'channel {record.topic} (schema {record.schema_id}, '
                           f'encoding {record.message_encoding})')
            return 0
        try:
            _register(store, schema)
            qos = parse_qos(record.metadata.get('offered_qos_profiles', ''))
            writer.add_topic(record.topic, schema.name, qos,
                             definition=schema.data.decode('utf-8'))
        except (BagError, TypesysError, ReaderError, UnicodeDecodeError) as err:
            skipped.append(f'channel {record.topic}: {err}')
            return 0
        topics[record.id] = record.topic
        counts.setdefault(record.topic, 0)
    elif isinstance(record, Message):
        topic = topics.get(record.channel_id)
        if topic is None:
            skipped.append(f'a message of unknown channel {record.channel_id}')
            return 0
        writer.write(topic, record.log_time, record.data)
        counts[topic] += 1
        return 1
    return 0


def _reason(err: BaseException, offset: int) -> str:
    text = ' '.join(str(err).split()) or 'unexpected end of file'
    return f'{type(err).__name__} at byte {offset}: {text}'


def _free_name(base: Path) -> Path:
    candidate, index = base, 1
    while candidate.exists() or candidate.is_symlink():
        index += 1
        candidate = base.with_name(f'{base.name}-{index}')
    return candidate


def _fsync_tree(path: Path) -> None:
    for item in [*sorted(path.iterdir()), path]:
        fd = os.open(item, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def recover_bag(path: os.PathLike, output: Optional[os.PathLike] = None) -> RecoveryResult:
    """Rebuild a finished rosbag2 bag from an unfinished MCAP recording.

    Parameters
    ----------
    path:
        The unfinished bag directory (one ``.mcap`` file, no ``metadata.yaml`` or no MCAP
        footer).
    output:
        Where to write the repaired bag (must not exist; the original stays untouched).
        Default: in place — the original directory is renamed to ``<bag>.unfinished``
        first and the repaired bag takes its name.

    Returns
    -------
    RecoveryResult

    Raises
    ------
    BagError
        ``kind='unrecoverable'`` when no complete message is found and the file is not a
        header followed by complete records (0-byte, garbage, zeros after the magic, a
        first chunk cut off) or the bag is not an MCAP recording; ``kind='busy'`` while a
        recorder still writes it; ``kind='exists'`` if ``output`` exists. Nothing is
        written or moved then.
    """
    bag = Path(path).absolute()
    if not bag.exists():
        raise BagError(f'no bag at {bag}: the path does not exist', kind='missing', path=bag)
    storage = _mcap_storage(bag)
    if not needs_recovery(bag):
        raise BagError(f'{bag} is a finished bag (metadata.yaml and MCAP footer present): '
                       'nothing to repair', kind='usage', path=bag)
    target = Path(output).absolute() if output is not None else bag
    if output is not None and (target.exists() or target.is_symlink()):
        raise BagError(f'{target} exists already; refusing to overwrite it', kind='exists',
                       path=target)
    target.parent.mkdir(parents=True, exist_ok=True)
    # Built as <parent>/.<name>.repair-<pid>/<name> so that every file name (and the
    # metadata record inside the MCAP) is already the final one.
    scratch = _free_name(target.parent / f'.{target.name}.repair-{os.getpid()}')
    tmp = scratch / target.name
    original = _free_name(bag.with_name(bag.name + ORIGINAL_SUFFIX)) if output is None else bag
    writer = BagWriter(tmp, 'mcap', typestore=get_typestore(Stores.EMPTY), flush_interval=None)
    try:
        scratch.mkdir()
        writer.open()
        try:
            result = _copy_records(storage, writer)
            if result.messages == 0 and (result.dropped_bytes or not result.storage_bytes):
                raise BagError(
                    f'unfinished bag {bag}: nothing recoverable — {storage.name} '
                    f'({result.storage_bytes} bytes) holds no complete message '
                    f'({result.stopped})', kind='unrecoverable', path=bag)
            writer.set_custom_data(RECOVERED_KEY, (
                f'{result.messages} messages recovered from an unfinished recording '
                f'({storage.name}, {result.storage_bytes} bytes, {result.dropped_bytes} '
                f'bytes dropped: {result.stopped}); original kept at {original.name}'))
        finally:
            writer.close()
        _fsync_tree(tmp)
        if output is None:
            bag.rename(original)
            try:
                tmp.rename(bag)
            except OSError:
                original.rename(bag)  # put the original back
                raise
        else:
            tmp.rename(target)
    except BaseException:
        shutil.rmtree(scratch, ignore_errors=True)
        raise
    scratch.rmdir()
    return RecoveryResult(target, original, result.messages, result.topics,
                          result.storage_bytes, result.dropped_bytes, result.stopped,
                          result.skipped)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``og-bag-repair <bag> [-o OUT]``: rebuild a finished bag from an unfinished one.

    Returns
    -------
    int
        0 when the bag was repaired (or is finished: nothing to do); 1 when nothing can be
        recovered or the bag cannot be read (one line on stderr); 2 for bad arguments.
    """
    parser = argparse.ArgumentParser(
        prog='og-bag-repair', description='Recover the bag of a killed recorder_node: write '
        'a finished rosbag2 bag (MCAP summary, metadata.yaml) with every message of the '
        'complete chunks. In place by default: the original is moved to <bag>.unfinished.')
    parser.add_argument('bag', type=Path, help='the unfinished bag directory')
    parser.add_argument('-o', '--output', type=Path, default=None,
                        help='write the repaired bag here instead (the original stays)')
    args = parser.parse_args(argv)
    try:
        if not needs_recovery(args.bag):
            info = bag_info(args.bag)  # raises for what is not repairable
            print(f'og-bag-repair: {args.bag} is a finished bag ({info.message_count} '
                  'messages): nothing to repair')
            return 0
        result = recover_bag(args.bag, args.output)
    except Exception as exc:  # never a traceback for a bad input
        return fail('og-bag-repair', exc, (BagError, OSError), f'cannot repair {args.bag}')
    print(f'og-bag-repair: {result.summary()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
