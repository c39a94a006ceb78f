"""Tests of surviving a killed recording: BagWriter's bounded flush and og_planner.bag.recovery.

A "kill" is a copy of the storage file taken while the writer is still open (what a SIGKILL
leaves on disk: the file was never closed), optionally cut at a byte offset. The repaired
bag is read with rosbags (:class:`rosbags.highlevel.AnyReader`) and with ``mcap``'s reader,
and compared with what was written.
"""
from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pytest

pytest.importorskip('og_interfaces_msgs.msg')
pytest.importorskip('rclpy.serialization')

from mcap.reader import make_reader
from og_interfaces_msgs.msg import BeliefState, ControlCommand
from rosbags.highlevel import AnyReader
from ruamel.yaml import YAML

from og_planner.bag.reader import RECOVERED_KEY, bag_info, messages_by_topic, to_builtin
from og_planner.bag.errors import BagError
from og_planner.bag.writer import BagWriter
from og_planner.bag.qos import qos_profile
from og_planner.bag.recovery import main, needs_recovery, recover_bag
from wire import wire_bytes

SENSOR = qos_profile('best_effort', 'volatile')
RELIABLE = qos_profile('reliable', 'volatile')
T0 = 1_700_000_000_000_000_000
PER_CHUNK = 7
CHUNKS = 6


def _message(i: int):
    if i % 2:
        return '/cmd', ControlCommand(step=i, values=[0.5, -0.25 * i])
    return '/executed_belief', BeliefState(step=i, mean=[0.1 * i, 2.0],
                                           covariance=[1.0 + i, 0.0, 0.0, 3.0])


def _open_writer(path: Path, **kwargs) -> BagWriter:
    writer = BagWriter(path, **kwargs).open()
    writer.add_topic('/cmd', 'og_interfaces_msgs/msg/ControlCommand', [RELIABLE])
    writer.add_topic('/executed_belief', 'og_interfaces_msgs/msg/BeliefState', [SENSOR])
    return writer


def _write(writer: BagWriter, indices) -> list:
    sent = []
    for i in indices:
        topic, msg = _message(i)
        writer.write(topic, T0 + 1000 * i, wire_bytes(msg))
        sent.append((topic, T0 + 1000 * i, msg))
    return sent


def _kill_copy(source: Path, dest: Path, size=None) -> Path:
    """Copy what a SIGKILL leaves: the bag directory with the storage file as it is on disk."""
    dest.mkdir()
    (storage,) = source.glob('*.mcap')
    data = storage.read_bytes()
    (dest / storage.name).write_bytes(data if size is None else data[:size])
    return dest


def _read_rosbags(path: Path) -> list:
    with AnyReader([path]) as reader:
        return [(c.topic, t, to_builtin(reader.deserialize(d, c.msgtype)))
                for c, t, d in reader.messages()]


def _read_mcap(path: Path) -> list:
    (storage,) = path.glob('*.mcap')
    with storage.open('rb') as handle:
        reader = make_reader(handle)
        return [(ch.topic, m.log_time, m.data) for _, ch, m in reader.iter_messages()]


def _expected(sent) -> list:
    return [(t, s, to_builtin(m)) for t, s, m in sent]


@pytest.fixture(scope='module')
def killed(tmp_path_factory):
    """Record CHUNKS flushed chunks; return the copy taken before close and the flush offsets."""
    root = tmp_path_factory.mktemp('killed')
    live = root / 'live'
    writer = _open_writer(live, flush_interval=None)
    sent, ends = [], []
    try:
        header = (live / 'live.mcap').stat().st_size
        for k in range(CHUNKS):
            sent += _write(writer, range(k * PER_CHUNK, (k + 1) * PER_CHUNK))
            assert writer.flush()
            ends.append((live / 'live.mcap').stat().st_size)
        unflushed = _write(writer, range(CHUNKS * PER_CHUNK, CHUNKS * PER_CHUNK + 3))
        snapshot = _kill_copy(live, root / 'snapshot')
    finally:
        writer.close()
    return {'snapshot': snapshot, 'sent': sent, 'ends': ends, 'header': header,
            'clean': live, 'unflushed': unflushed}


def test_header_is_on_disk_at_once_and_flush_is_timed(tmp_path):
    """The storage file is never 0 bytes, and the timer flushes without any call."""
    writer = _open_writer(tmp_path / 'timed', flush_interval=0.05)
    try:
        assert (tmp_path / 'timed' / 'timed.mcap').stat().st_size > 8
        sent = _write(writer, range(5))
        deadline = time.monotonic() + 20.0
        while writer.flushes == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert writer.flushes >= 1, 'the flush timer never closed a chunk'
        snapshot = _kill_copy(tmp_path / 'timed', tmp_path / 'snap')
    finally:
        writer.close()
    result = recover_bag(snapshot, tmp_path / 'repaired')
    assert result.messages == 5
    assert _read_rosbags(tmp_path / 'repaired') == _expected(sent)


def test_recovered_bag_equals_what_was_flushed(killed, tmp_path):
    snapshot = tmp_path / 'snap'
    shutil.copytree(killed['snapshot'], snapshot)
    assert needs_recovery(snapshot)
    with pytest.raises(BagError) as info:
        bag_info(snapshot)
    assert info.value.kind == 'unfinished' and 'og-bag-repair' in str(info.value)
    original_bytes = (snapshot / 'live.mcap').read_bytes()

    result = recover_bag(snapshot)  # in place: the original is moved aside, intact
    assert result.path == snapshot and result.original == tmp_path / 'snap.unfinished'
    assert (result.original / 'live.mcap').read_bytes() == original_bytes
    assert result.messages == CHUNKS * PER_CHUNK and result.dropped_bytes == 0
    assert result.topics == {'/cmd': 21, '/executed_belief': 21}
    assert 'unfinished bag' in result.summary() and '42 messages' in result.summary()
    assert sorted(p.name for p in snapshot.iterdir()) == ['metadata.yaml', 'snap.mcap']
    assert not needs_recovery(snapshot)

    # Everything flushed is back, exactly, in rosbags and in mcap's reader; the unflushed
    # tail is not.
    assert _read_rosbags(snapshot) == _expected(killed['sent'])
    assert _read_mcap(snapshot) == [
        (t, s, wire_bytes(m)) for t, s, m in killed['sent']]
    # Same topics, types, RIHS01 hashes and offered QoS as the cleanly closed bag.
    clean, repaired = bag_info(killed['clean']), bag_info(snapshot)
    assert {t: (i.msgtype, i.type_hash, i.offered_qos) for t, i in repaired.topics.items()} \
        == {t: (i.msgtype, i.type_hash, i.offered_qos) for t, i in clean.topics.items()}
    assert clean.message_count == CHUNKS * PER_CHUNK + len(killed['unflushed'])
    meta = YAML(typ='safe').load((snapshot / 'metadata.yaml').read_text())
    info_yaml = meta['rosbag2_bagfile_information']
    assert info_yaml['version'] == 9 and info_yaml['relative_file_paths'] == ['snap.mcap']
    assert info_yaml['message_count'] == 42
    assert '42 messages recovered' in repaired.custom_data[RECOVERED_KEY]

    with pytest.raises(BagError) as info:  # a finished bag is left alone
        recover_bag(snapshot)
    assert info.value.kind == 'usage' and 'nothing to repair' in str(info.value)


def test_recovery_at_any_cut(killed, tmp_path):
    """Cut anywhere: a prefix of the messages comes back, every complete chunk of it."""
    data = (killed['snapshot'] / 'live.mcap').read_bytes()
    ends, sent = killed['ends'], killed['sent']
    cuts = sorted({*range(killed['header'] - 3, killed['header'] + 3), *ends,
                   *(e - 1 for e in ends), *(e + 1 for e in ends if e < len(data)),
                   *range(killed['header'] + 5, len(data), max(1, len(data) // 37))})
    for n, cut in enumerate(c for c in cuts if 0 < c <= len(data)):
        bag = _kill_copy(killed['snapshot'], tmp_path / f'cut{n}', size=cut)
        complete = sum(1 for e in ends if e <= cut) * PER_CHUNK
        try:
            result = recover_bag(bag, tmp_path / f'out{n}')
        except BagError as err:
            assert complete == 0 and err.kind == 'unrecoverable', (cut, err)
            assert 'nothing recoverable' in str(err)
            assert not (tmp_path / f'out{n}').exists()
            continue
        # A cut inside a chunk's message indexes keeps that (complete) chunk too.
        assert complete <= result.messages <= complete + PER_CHUNK, cut
        assert result.messages % PER_CHUNK == 0 and result.dropped_bytes <= cut
        got = _read_rosbags(tmp_path / f'out{n}')
        assert got == _expected(sent[:result.messages]), cut
        assert len(_read_mcap(tmp_path / f'out{n}')) == result.messages
        assert (bag / 'live.mcap').read_bytes() == data[:cut]  # the original untouched


@pytest.mark.parametrize('content, needle', [
    (b'', 'the file is empty'),
    (b'\x00' + os.urandom(4095), 'InvalidMagic'),
    (b'\x89MCAP0\r\n', 'ends inside the MCAP magic and header'),
])
def test_nothing_recoverable(tmp_path, content, needle):
    bag = tmp_path / 'bad'
    bag.mkdir()
    (bag / 'bad.mcap').write_bytes(content)
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(BagError) as info:
        recover_bag(bag)
    err = info.value
    assert err.kind == 'unrecoverable' and 'nothing recoverable' in str(err)
    assert needle in str(err) and str(bag) in str(err) and '\n' not in str(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing half-written
    assert (bag / 'bad.mcap').read_bytes() == content


def test_header_only_recording_is_an_empty_bag(tmp_path):
    """Killed before its first flush: the header and nothing else, an empty (valid) bag."""
    writer = _open_writer(tmp_path / 'early')  # killed before any message
    try:
        snapshot = _kill_copy(tmp_path / 'early', tmp_path / 'snap')
    finally:
        writer.close()
    result = recover_bag(snapshot, tmp_path / 'repaired')
    assert (result.messages, result.topics, result.dropped_bytes) == (0, {}, 0)
    assert 'recovered 0 messages' in result.summary()
    info = bag_info(tmp_path / 'repaired')
    assert info.message_count == 0 and info.topics == {}
    assert '0 messages recovered' in info.custom_data[RECOVERED_KEY]
    assert _read_rosbags(tmp_path / 'repaired') == [] == _read_mcap(tmp_path / 'repaired')


#: A file of zeros this long after the MCAP magic (sparse: it costs no disk).
ZEROS = 2**30


def _sparse_zeros(path: Path, head: bytes, zeros: int = ZEROS) -> Path:
    """Write ``head`` then ``zeros`` zero bytes (a hole: truncate, no data written)."""
    with path.open('wb') as handle:
        handle.write(head)
        handle.truncate(len(head) + zeros)
    return path


def test_zeros_after_the_magic_are_refused_clearly(tmp_path, capsys):
    """1 GiB of zeros after the magic: nothing recoverable, said at the first record.

    (How fast: ``bench/bench_bad_bags.py``; the reader never walks the zeros.)
    """
    bag = tmp_path / 'zeros'
    bag.mkdir()
    _sparse_zeros(bag / 'zeros.mcap', b'\x89MCAP0\r\n')
    with pytest.raises(BagError) as info:
        recover_bag(bag)
    err = str(info.value)
    assert info.value.kind == 'unrecoverable' and 'nothing recoverable' in err, err
    assert 'zeros at byte 8' in err and f'{ZEROS + 8} bytes' in err and '\n' not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ['zeros']  # nothing written
    assert main([str(bag)]) == 1
    out = capsys.readouterr().err
    assert out.startswith('og-bag-repair: ') and out.count('\n') == 1, out
    assert 'nothing recoverable' in out and 'zeros at byte 8' in out


@pytest.mark.parametrize('head, needle', [
    (b'\x89MCAP0\r\n\x07' + bytes(8), 'no MCAP header record after the magic'),
    (b'\x89MCAP0\r\n\x42' + bytes(8), 'impossible record at byte 8: opcode 0x42'),
    (b'\x89MCAP0\r\n\x01' + (2**40).to_bytes(8, 'little'), 'ends inside the MCAP magic'),
])
def test_impossible_first_record_is_refused(tmp_path, head, needle):
    bag = tmp_path / 'bad'
    bag.mkdir()
    _sparse_zeros(bag / 'bad.mcap', head, 2**20)
    with pytest.raises(BagError) as info:
        recover_bag(bag)
    assert info.value.kind == 'unrecoverable' and needle in str(info.value), info.value


def test_zeros_after_complete_chunks_keep_the_chunks(killed, tmp_path):
    """A file system that extended the file with zeros (e.g. a power cut): the chunks before."""
    bag = tmp_path / 'tail'
    bag.mkdir()
    data = (killed['snapshot'] / 'live.mcap').read_bytes()
    _sparse_zeros(bag / 'live.mcap', data)
    result = recover_bag(bag, tmp_path / 'repaired')
    assert result.messages == CHUNKS * PER_CHUNK and result.dropped_bytes == ZEROS
    assert result.stopped.startswith(f'zeros at byte {len(data)}'), result.stopped
    assert _read_rosbags(tmp_path / 'repaired') == _expected(killed['sent'])


def test_bag_being_recorded_is_refused(tmp_path):
    writer = _open_writer(tmp_path / 'live', flush_interval=None)
    try:
        _write(writer, range(3))
        writer.flush()
        with pytest.raises(BagError) as info:
            recover_bag(tmp_path / 'live')
        assert info.value.kind == 'busy' and 'still being recorded' in str(info.value)
        assert sorted(p.name for p in tmp_path.iterdir()) == ['live']
    finally:
        writer.close()
    assert messages_by_topic(tmp_path / 'live')['/cmd'][0].message.step == 1


def test_flushed_chunks_do_not_change_a_clean_bag(killed):
    """A bag closed normally after many flushes reads back in full in both readers."""
    everything = killed['sent'] + killed['unflushed']
    assert _read_rosbags(killed['clean']) == _expected(everything)
    assert len(_read_mcap(killed['clean'])) == len(everything)
    assert not needs_recovery(killed['clean'])


def test_og_bag_repair_command(killed, tmp_path, capsys):
    bag = tmp_path / 'cli'
    shutil.copytree(killed['snapshot'], bag)
    assert main([str(bag)]) == 0
    out = capsys.readouterr().out
    assert out.startswith('og-bag-repair: unfinished bag') and '42 messages' in out
    assert (tmp_path / 'cli.unfinished' / 'live.mcap').is_file()
    assert main([str(bag)]) == 0
    assert 'nothing to repair' in capsys.readouterr().out
    empty = tmp_path / 'empty'
    empty.mkdir()
    (empty / 'empty.mcap').write_bytes(b'')
    assert main([str(empty)]) == 1
    err = capsys.readouterr().err
    assert err.startswith('og-bag-repair: ') and err.count('\n') == 1
    assert 'nothing recoverable' in err and 'Traceback' not in err
    assert main([str(tmp_path / 'nope')]) == 1
    assert 'does not exist' in capsys.readouterr().err


def test_bad_flush_interval(tmp_path):
    for bad in (0, -1.0, 'fast', True, float('nan')):
        with pytest.raises(BagError) as info:
            BagWriter(tmp_path / 'x', flush_interval=bad)
        assert 'flush_interval' in str(info.value)
    assert not (tmp_path / 'x').exists()


def test_og_bag_repair_relative_path_and_output(killed, tmp_path, monkeypatch, capsys):
    shutil.copytree(killed['snapshot'], tmp_path / 'rel')
    before = (tmp_path / 'rel' / 'live.mcap').read_bytes()
    monkeypatch.chdir(tmp_path)
    assert main(['rel', '-o', 'fixed']) == 0
    assert 'repaired bag' in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ['fixed', 'rel']  # no leftovers
    assert sorted(p.name for p in (tmp_path / 'rel').iterdir()) == ['live.mcap']
    assert (tmp_path / 'rel' / 'live.mcap').read_bytes() == before
    assert bag_info(tmp_path / 'fixed').message_count == CHUNKS * PER_CHUNK
    assert main(['rel', '-o', 'fixed']) == 1  # never overwrites
    assert 'exists already' in capsys.readouterr().err
    monkeypatch.chdir(tmp_path / 'rel')
    assert main(['.']) == 0
    assert (tmp_path / 'rel.unfinished' / 'live.mcap').read_bytes() == before
