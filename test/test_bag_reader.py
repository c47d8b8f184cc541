"""gear_bench.bags.reader: exact sample times, and clear errors/warnings for bad bags."""
import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from gear_bench.bags.reader import BagError, read_bag
from gear_bench.bags.synthesis import write_block_bag

FS = 50_000
N = 500
ENC = ('pinion_counts[count]', 'wheel_counts[count]', 'pinion_angle[rad]', 'wheel_angle[rad]')
TORQUE = ('input_torque[N*m]', 'output_torque[N*m]', 'input_speed[rpm]', 'output_speed[rpm]')
ACCEL = ('accel_loa[m/s^2]', 'accel_x[m/s^2]')


def streams(n_blocks=40, t_start_ns=5 * 10**9, drop=(), gap_after=None, nan_at=None):
    """Blocks of a 600 rpm run; ``drop`` removes blocks (seq gap), ``gap_after`` shifts later t0."""
    out = {'/bench/daq/encoders': [], '/bench/daq/torque': [], '/bench/daq/accel': [],
           '/bench/drive/block': [], '/bench/brake/block': []}
    count = 2 * np.pi / 14400
    for k in range(n_blocks):
        t0 = t_start_ns + k * N * 20_000 + (10**7 if gap_after is not None and k > gap_after else 0)
        t = (np.arange(N) + k * N) / FS
        th1 = 20 * np.pi * t
        th2 = th1 * 21 / 37
        c1, c2 = np.floor(th1 / count), np.floor(th2 / count)
        enc = np.column_stack([c1, c2, c1 * count, c2 * count])
        acc = np.column_stack([np.sin(2 * np.pi * 210 * t), np.zeros(N)])
        if nan_at is not None and k == nan_at:
            acc[3, 0] = np.nan
        if k in drop:
            continue
        out['/bench/daq/encoders'].append((t0, FS, k, ENC, enc))
        out['/bench/daq/torque'].append((t0, FS, k, TORQUE, np.tile([5.0, 8.8, 600.0, 340.5], (N, 1))))
        out['/bench/daq/accel'].append((t0, FS, k, ACCEL, acc))
        out['/bench/drive/block'].append((t0, 100, k, ('speed_reference[rpm]', 'drive_enabled[-]', 'motor_speed[rpm]'), [[600.0, 1.0, 3000.0]]))
        out['/bench/brake/block'].append((t0, 100, k, ('brake_torque[N*m]', 'brake_current[A]'), [[8.8, 0.2]]))
    return out


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_reads_exact_times_from_block_labels(tmp_path, storage):
    write_block_bag(tmp_path / 'bag', streams(), storage)
    bag = read_bag(tmp_path / 'bag')
    assert bag.storage == storage and bag.namespace == '/bench' and bag.warnings == []
    enc = bag.measured('daq/encoders')
    assert enc.time_ns[0] == 5 * 10**9 and enc.time_ns[N] == 5 * 10**9 + N * 20_000
    assert np.all(np.diff(enc.time_ns) == 20_000)
    assert enc.data.shape == (40 * N, 4) and enc.fs_hz == FS
    assert enc.channel('wheel_angle[rad]')[-1] == pytest.approx(2 * np.pi * 5.676 * 0.4, rel=1e-3)
    assert bag.measured('brake/block').channel('brake_torque').tolist() == [8.8] * 40


def test_dropped_blocks_and_time_gaps_are_warnings(tmp_path):
    write_block_bag(tmp_path / 'drop', streams(drop=(10, 11)), 'mcap')
    bag = read_bag(tmp_path / 'drop')
    enc = bag.measured('daq/encoders')
    assert enc.dropped_blocks == 2 and enc.gaps == [(10 * N, 2 * N * 20_000)]
    assert any('/bench/daq/encoders: 2 block(s) dropped after seq=9' in w for w in bag.warnings)
    write_block_bag(tmp_path / 'gap', streams(gap_after=20), 'mcap')
    bag = read_bag(tmp_path / 'gap')
    assert bag.measured('daq/accel').gaps == [(21 * N, 10**7)]
    assert any('time gap of 0.010000 s after seq=20' in w for w in bag.warnings)


def test_missing_topic(tmp_path):
    s = streams()
    del s['/bench/daq/torque']
    write_block_bag(tmp_path / 'bag', s)
    with pytest.raises(BagError, match='measured topic /bench/daq/torque is missing'):
        read_bag(tmp_path / 'bag')


def test_missing_optional_topic_is_a_warning(tmp_path):
    s = streams()
    del s['/bench/brake/block']
    write_block_bag(tmp_path / 'bag', s)
    assert any('/bench/brake/block not recorded' in w for w in read_bag(tmp_path / 'bag').warnings)


def test_wrong_type(tmp_path):
    s = streams()
    del s['/bench/daq/accel']
    ts = get_typestore(Stores.ROS2_KILTED)
    msg = ts.types['std_msgs/msg/Float64'](data=1.0)
    write_block_bag(tmp_path / 'bag', s, extra_messages=[('/bench/daq/accel', 'std_msgs/msg/Float64', 1, msg)])
    with pytest.raises(BagError, match='/bench/daq/accel has type std_msgs/msg/Float64'):
        read_bag(tmp_path / 'bag')


def test_missing_channel(tmp_path):
    s = streams()
    s['/bench/daq/accel'] = [(t0, fs, k, ('accel_x[m/s^2]',), d[:, 1:]) for t0, fs, k, _, d in s['/bench/daq/accel']]
    write_block_bag(tmp_path / 'bag', s)
    with pytest.raises(BagError, match="/bench/daq/accel has no channel 'accel_loa"):
        read_bag(tmp_path / 'bag')


def test_too_short_for_one_wheel_revolution(tmp_path):
    write_block_bag(tmp_path / 'bag', streams(n_blocks=10))
    with pytest.raises(BagError, match='too short: the wheel turned 0.56. rev'):
        read_bag(tmp_path / 'bag')


def test_nan_is_an_error_naming_topic_channel_and_time(tmp_path):
    write_block_bag(tmp_path / 'bag', streams(nan_at=7))
    with pytest.raises(BagError, match=r'/bench/daq/accel: channel accel_loa\[m/s\^2\] is nan at t=5.07006'):
        read_bag(tmp_path / 'bag')


def test_truth_refused_unless_asked(tmp_path):
    s = streams()
    s['/bench/truth/plant'] = [(t0, fs, k, ('dte[m]',), d[:, :1] * 0) for t0, fs, k, _, d in s['/bench/daq/accel']]
    write_block_bag(tmp_path / 'bag', s)
    assert '/bench/truth/plant' not in read_bag(tmp_path / 'bag').topics
    with pytest.raises(BagError, match='/bench/truth/plant is ground truth'):
        read_bag(tmp_path / 'bag', topics=['daq/encoders', 'truth/plant'])
    assert '/bench/truth/plant' in read_bag(tmp_path / 'bag', include_truth=True).topics


def test_not_a_bag(tmp_path):
    with pytest.raises(BagError, match='not a directory'):
        read_bag(tmp_path / 'nothing')
    (tmp_path / 'killed').mkdir()
    with pytest.raises(BagError, match='bag-recover'):
        read_bag(tmp_path / 'killed')
