"""Sample-block framing shared by the bench topics and the bag readers.

A *block* is a run of consecutive DAQ samples of several channels. On the wire
it is a ``std_msgs/Float64MultiArray`` whose layout is self-describing::

    layout.dim[0].label = "sample|t0_ns=<int>|fs_hz=<int>|seq=<int>"
    layout.dim[0].size  = n_samples,  stride = n_samples * n_channels
    layout.dim[1].label = "channel|<name>[<unit>],<name>[<unit>],..."
    layout.dim[1].size  = n_channels, stride = n_channels
    data                = row-major samples x channels

Sample ``k`` of the block was acquired at exactly ``t0_ns + k * 1e9 / fs_hz``
nanoseconds (``fs_hz`` divides 1e9 for the bench's 50 kHz). ``seq`` counts
blocks from 0 on each topic, so a missing block shows as a gap in ``seq`` and
in ``t0_ns``. This module has no ROS import: it builds and parses the labels.
"""
from dataclasses import dataclass

import numpy as np

__all__ = ['Block', 'sample_label', 'channel_label', 'parse_sample_label',
           'parse_channel_label', 'BlockFormatError']


class BlockFormatError(ValueError):
    """A block's layout labels do not follow the documented framing."""


@dataclass(frozen=True)
class Block:
    """Decoded sample block.

    Attributes
    ----------
    t0_ns : int
        Acquisition time of the first sample, ns.
    fs_hz : int
        Sample rate, Hz.
    seq : int
        Block sequence number on its topic, from 0.
    channels : tuple of str
        Channel names, each with its unit in brackets, e.g. ``'dte[m]'``.
    data : ndarray, shape (n_samples, n_channels)
        Samples, SI units as named in ``channels``.
    """

    t0_ns: int
    fs_hz: int
    seq: int
    channels: tuple
    data: np.ndarray

    @property
    def n_samples(self):
        return self.data.shape[0]

    @property
    def period_ns(self):
        return 10**9 // self.fs_hz

    def times_ns(self):
        """Exact acquisition time of every sample, int64 ns."""
        return self.t0_ns + np.arange(self.n_samples, dtype=np.int64) * (10**9 // self.fs_hz)

    def channel(self, name):
        """Column of ``name`` (with or without the ``[unit]`` suffix)."""
        for i, c in enumerate(self.channels):
            if c == name or c.split('[', 1)[0] == name:
                return self.data[:, i]
        raise KeyError('channel %r not in block (has %s)' % (name, ', '.join(self.channels)))


def sample_label(t0_ns, fs_hz, seq):
    """Label of dim[0] carrying the block's timing."""
    if 10**9 % int(fs_hz):
        raise BlockFormatError('fs_hz=%r: the sample period must be a whole number of ns' % fs_hz)
    return 'sample|t0_ns=%d|fs_hz=%d|seq=%d' % (int(t0_ns), int(fs_hz), int(seq))


def channel_label(channels):
    """Label of dim[1] listing ``name[unit]`` channel names."""
    for c in channels:
        if ',' in c or '|' in c or not c.endswith(']') or '[' not in c:
            raise BlockFormatError('channel %r must look like name[unit] without , or |' % c)
    return 'channel|' + ','.join(channels)


def parse_sample_label(label):
    """Return ``(t0_ns, fs_hz, seq)`` from a dim[0] label."""
    parts = label.split('|')
    if parts[0] != 'sample':
        raise BlockFormatError('dim[0] label %r does not start with "sample|"' % label)
    fields = {}
    for p in parts[1:]:
        key, _, value = p.partition('=')
        fields[key] = value
    try:
        return int(fields['t0_ns']), int(fields['fs_hz']), int(fields['seq'])
    except (KeyError, ValueError):
        raise BlockFormatError('dim[0] label %r lacks integer t0_ns, fs_hz, seq' % label) from None


def parse_channel_label(label):
    """Return the tuple of channel names from a dim[1] label."""
    head, _, names = label.partition('|')
    if head != 'channel' or not names:
        raise BlockFormatError('dim[1] label %r does not look like "channel|a[unit],b[unit]"' % label)
    return tuple(names.split(','))


def decode(dims, data):
    """Build a :class:`Block` from layout dims ``[(label, size, stride), ...]`` and flat data."""
    if len(dims) != 2:
        raise BlockFormatError('a block has 2 layout dims, got %d' % len(dims))
    t0_ns, fs_hz, seq = parse_sample_label(dims[0][0])
    channels = parse_channel_label(dims[1][0])
    n, c = int(dims[0][1]), int(dims[1][1])
    if c != len(channels):
        raise BlockFormatError('dim[1].size=%d but %d channel names' % (c, len(channels)))
    arr = np.asarray(data, dtype=np.float64)
    if arr.size != n * c:
        raise BlockFormatError('data has %d values, layout says %d x %d' % (arr.size, n, c))
    return Block(t0_ns, fs_hz, seq, channels, arr.reshape(n, c))
