"""Bag layout shared by the recorder, bag-recover and bag readers (no ROS import).

A gear_bench bag is a rosbag2 directory plus the sidecar ``gear_bench.yaml``
(rewritten atomically at every recorder flush) with the recording state, the
namespace and, per topic, its type, whether it is ground truth and the counts
received. Ground-truth topics keep their ``<ns>/truth/...`` names and are
listed in metadata.yaml ``custom_data[TRUTH_KEY]`` (comma-separated): a bag
reader must refuse them unless explicitly asked.
"""
import os

import yaml

SIDECAR = 'gear_bench.yaml'
#: metadata.yaml custom_data key: comma-separated list of ground-truth topics.
TRUTH_KEY = 'gear_bench.truth_topics'
#: metadata.yaml custom_data key: JSON {topic: {received, missing_blocks, ...}}.
COUNTS_KEY = 'gear_bench.counts'


def write_sidecar(bag_path, info):
    """Atomically (re)write ``<bag>/gear_bench.yaml``."""
    path = os.path.join(bag_path, SIDECAR)
    tmp = path + '.tmp'
    with open(tmp, 'w') as f:
        yaml.safe_dump(info, f, sort_keys=True)
    os.replace(tmp, path)


def read_sidecar(bag_path):
    """The sidecar dict, or None when the bag has none."""
    path = os.path.join(bag_path, SIDECAR)
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return yaml.safe_load(f)


def truth_topics(custom_data, sidecar=None):
    """Set of ground-truth topics named by metadata custom_data and/or the sidecar."""
    names = set(t for t in (custom_data or {}).get(TRUTH_KEY, '').split(',') if t)
    for topic, info in ((sidecar or {}).get('topics') or {}).items():
        if info.get('truth'):
            names.add(topic)
    return names
