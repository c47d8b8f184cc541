"""Damaged bags: a clear error naming the fix, and `bag-recover --force` keeps what is readable."""
import argparse
import os

import numpy as np
import pytest
from mcap.records import ChunkIndex
from mcap.stream_reader import StreamReader

from gear_bench.bags import reader as bag_reader
from gear_bench.bags.reader import BagError, read_bag
from gear_bench.commands import bag_recover
from gear_bench.bags.synthesis import write_block_bag
from gear_model.analysis.measurement import Measurement
from test_bag_reader import N, streams

N_BLOCKS = 200          # 2 s of 50 kHz blocks on five topics: ~9 MB, several 1 MiB mcap chunks


def recover_cli(*argv):
    """`gear-bench bag-recover ...` parsed by the sub-command's own arguments."""
    parser = argparse.ArgumentParser()
    bag_recover.add_arguments(parser)
    return bag_recover.run(parser.parse_args(list(argv)))


def storage_file(bag):
    return os.path.join(bag, next(f for f in os.listdir(bag) if f.endswith('.mcap')))


def chunk_offsets(bag):
    with open(storage_file(bag), 'rb') as f:
        return [r.chunk_start_offset for r in StreamReader(f, emit_chunks=True).records
                if isinstance(r, ChunkIndex)]


@pytest.fixture
def bag(tmp_path):
    path = str(tmp_path / 'bag')
    write_block_bag(path, streams(n_blocks=N_BLOCKS), 'mcap')
    return path


def seqs(data, topic):
    """Block sequence numbers of ``topic`` in the bag as read."""
    ts = data.measured(topic)
    return sorted(set((ts.time_ns[::N] - data.measured('daq/encoders').time_ns[0]) // (N * 20_000)))


def test_damaged_chunk_is_an_error_naming_the_fix_and_recovery_keeps_the_other_chunks(bag, capsys):
    offsets = chunk_offsets(bag)
    assert len(offsets) >= 5
    with open(storage_file(bag), 'r+b') as f:       # a damaged sector over the third chunk's header
        f.seek(offsets[2])
        f.write(bytes(4096))
    with pytest.raises(BagError, match='damaged.*bag-recover --force'):
        read_bag(bag)
    assert recover_cli(bag) == 1                    # closed cleanly: refused without --force
    assert recover_cli('--force', bag) == 0
    out = capsys.readouterr().out
    assert 'lost: unreadable bytes %d-%d' % (offsets[2], offsets[3]) in out
    data = read_bag(bag)
    encoders = seqs(data, 'daq/encoders')
    # the blocks of the other chunks are all there; the lost chunk is a seq gap, reported
    assert encoders[0] == 0 and encoders[-1] == N_BLOCKS - 1
    assert 0 < N_BLOCKS - len(encoders) < N_BLOCKS / 3
    assert any('daq/encoders' in w and 'dropped' in w for w in data.warnings)
    assert any(f.endswith('.damaged') for f in os.listdir(bag))


def test_truncated_storage_of_a_closed_bag_says_force_and_keeps_the_readable_part(bag, capsys):
    path = storage_file(bag)
    size = os.path.getsize(path)
    with open(path, 'r+b') as f:
        f.truncate(int(size * 0.6))
    with pytest.raises(BagError, match=r'bag-recover --force'):
        read_bag(bag)
    assert recover_cli('--force', bag) == 0
    assert 'truncated at byte' in capsys.readouterr().out
    data = read_bag(bag)
    encoders = seqs(data, 'daq/encoders')
    assert encoders == list(range(len(encoders)))   # complete from the start, no holes
    assert 0.4 * N_BLOCKS < len(encoders) < 0.7 * N_BLOCKS


def test_force_recovery_of_an_intact_bag_keeps_every_message(bag):
    before = {t: ts.n_blocks for t, ts in read_bag(bag).topics.items()}
    assert recover_cli('--force', bag) == 0
    data = read_bag(bag)
    assert {t: ts.n_blocks for t, ts in data.topics.items()} == before and data.warnings == []


def test_dropped_torque_blocks_leave_out_their_samples(tmp_path):
    blocks = streams(n_blocks=60)
    blocks['/bench/daq/torque'] = [b for b in blocks['/bench/daq/torque'] if b[2] not in (20, 21)]
    write_block_bag(tmp_path / 'drop', blocks, 'mcap')
    m = Measurement.from_bag(read_bag(tmp_path / 'drop'))
    assert m.time_s.size == 58 * N
    # the samples kept are the ones measured together: times jump over the two missing blocks
    jump = np.flatnonzero(np.diff(m.time_s) > 1.5 / 50_000)
    assert jump.tolist() == [20 * N - 1]
    assert any('left out' in w for w in m.warnings)


def test_a_block_recorded_twice_is_kept_once_but_two_different_blocks_of_one_seq_are_refused(tmp_path):
    blocks = streams(n_blocks=60)
    blocks['/bench/daq/accel'].insert(31, blocks['/bench/daq/accel'][30])      # delivered twice
    write_block_bag(tmp_path / 'twice', blocks, 'mcap')
    data = read_bag(tmp_path / 'twice')
    assert data.measured('daq/accel').n_blocks == 60
    assert any('/bench/daq/accel: 1 block(s) recorded twice' in w for w in data.warnings)
    t0, fs, seq, channels, values = blocks['/bench/daq/encoders'][40]
    blocks['/bench/daq/encoders'].append((t0 + 10**9, fs, seq, channels, values))   # another recording's seq 40
    write_block_bag(tmp_path / 'mixed', blocks, 'mcap')
    with pytest.raises(BagError, match='two different blocks with seq=40.*two recordings'):
        read_bag(tmp_path / 'mixed')


def test_a_bag_too_large_for_memory_is_refused_naming_a_window_that_fits(tmp_path, monkeypatch):
    write_block_bag(tmp_path / 'long', streams(n_blocks=100), 'mcap')
    size = os.path.getsize(storage_file(str(tmp_path / 'long')))
    monkeypatch.setattr(bag_reader, 'available_memory_bytes', lambda: int(1.5 * size))   # a small machine
    with pytest.raises(BagError, match=r'needs ~.* GB of memory.*--window 0:[\d.]+ \[s\]') as error:
        read_bag(tmp_path / 'long')
    start, end = (float(x) for x in str(error.value).rsplit('--window ', 1)[1].split()[0].split(':'))
    data = read_bag(tmp_path / 'long', window_s=(start, end))        # the window it names fits
    assert 0 < data.measured('daq/encoders').n_blocks < 100


def test_a_window_reads_the_messages_stamped_in_it(tmp_path):
    write_block_bag(tmp_path / 'bag', streams(n_blocks=100), 'mcap')
    whole = read_bag(tmp_path / 'bag').measured('daq/encoders')
    part = read_bag(tmp_path / 'bag', window_s=(0.3, 0.8)).measured('daq/encoders')
    # blocks are stamped with their last sample: those ending in [0.3, 0.8) s after the first stamp
    assert part.n_blocks == 50 and part.time_ns[0] == whole.time_ns[30 * N]
    with pytest.raises(BagError, match='window 5:6 s is empty: the bag .* lasts 1.00 s'):
        read_bag(tmp_path / 'bag', window_s=(5.0, 6.0))


def test_bags_without_the_bench_topics_name_what_they_hold(tmp_path):
    foreign = {'/robot/joint_states_blocks': streams(n_blocks=5)['/bench/daq/encoders']}
    write_block_bag(tmp_path / 'foreign', foreign, 'mcap')
    with pytest.raises(BagError, match=r'no <ns>/daq/encoders topic \(topics: /robot/joint_states_blocks\)'):
        read_bag(tmp_path / 'foreign')
    empty = {t: [] for t in streams(n_blocks=1)}
    write_block_bag(tmp_path / 'empty', empty, 'mcap')
    with pytest.raises(BagError, match='/bench/daq/encoders is in the bag but has no messages'):
        read_bag(tmp_path / 'empty')
    elsewhere = {t.replace('/bench/', '/rig2/'): b for t, b in streams(n_blocks=40).items()}
    write_block_bag(tmp_path / 'rig2', elsewhere, 'mcap')
    assert read_bag(tmp_path / 'rig2').namespace == '/rig2'          # any namespace, found from the topics
