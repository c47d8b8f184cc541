"""Campaigns on dask.distributed (issue 12): a synthetic endurance test, real clusters, faults.

The bags come from gear_bench.synthetic.endurance: a bench drawn away from the model
(gear_bench.synthetic.drawn_bench), a healthy bag to calibrate on, then bags in which wheel
tooth 11 cracks (stiffness loss 0.15 -> 0.45) while the POM modulus falls 6 %.
The campaign never sees the answer key; the tests compare its table with it.
"""
import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from gear_bench.dashboard.browser import free_port

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
N_BAGS = 4
LOSS = 'best.tooth_defect.stiffness_loss'


def gear_bench(*args, timeout=900):
    return subprocess.run([sys.executable, '-m', 'gear_bench.cli', *args], capture_output=True, text=True,
                          cwd=REPO, timeout=timeout)


@pytest.fixture(scope='module')
def endurance(tmp_path_factory):
    """The endurance bags, and a campaign over them on a LocalCluster of 2 workers (calibrating first)."""
    root = tmp_path_factory.mktemp('endurance')
    bags = root / 'bags'
    out = gear_bench('endurance', str(bags), '--bags', str(N_BAGS))
    assert out.returncode == 0, out.stderr
    with open(bags / 'answer_key.json') as fh:
        key = json.load(fh)
    paths = [str(bags / b['bag']) for b in key['bags']]
    run = gear_bench('campaign', *paths, '--calibrate-on', str(bags / 'healthy'), '--workers', '2',
                     '--out', str(root / 'campaign'))
    assert run.returncode == 0, run.stdout + run.stderr
    return {'root': root, 'key': key, 'bags': paths, 'out': root / 'campaign', 'stdout': run.stdout}


def results(out_dir):
    return sorted(os.listdir(os.path.join(out_dir, 'results')))


def test_local_cluster_campaign_recovers_the_growing_crack_within_its_uncertainties(endurance):
    frame = pd.read_parquet(endurance['out'] / 'campaign.parquet')
    csv = pd.read_csv(endurance['out'] / 'campaign.csv')
    assert len(frame) == len(csv) == N_BAGS                     # one row per bag and condition (one condition)
    assert list(frame['bag']) == endurance['bags'] and (frame['status'] == 'done').all()
    assert (frame['verdict'] == 'missing_effect').all() and (frame['effect'] == 'tooth_defect').all()
    assert (frame['best.tooth_defect.wheel_tooth'] == endurance['key']['tooth']).all()
    truth = [b['stiffness_loss'] for b in endurance['key']['bags']]
    for fitted, sd, true in zip(frame[LOSS], frame[LOSS + '_sd'], truth):
        assert abs(fitted - true) < max(3 * sd, 0.05 * true), (fitted, sd, true)
    with open(endurance['out'] / 'trends.json') as fh:
        trends = json.load(fh)
    trend = trends[LOSS]
    true_slope = (truth[-1] - truth[0]) / (N_BAGS - 1)
    assert trend['x'] == 'bag_index' and abs(trend['slope'] - true_slope) < 3 * trend['slope_se'], trend
    # the softening POM: the fitted modulus falls (the crack's loss trades against it: docs/campaign.md)
    assert trends['pom_modulus_scale']['slope'] < -2 * trends['pom_modulus_scale']['slope_se']
    sd = frame['pom_modulus_scale_sd'].astype(float)
    assert ((sd > 0) & (sd < 0.05)).all(), list(sd)           # the nuisance's 1 sigma of the joint fit
    # the condition indicators of the wheel's DTE TSA trend up with the crack (NA4 against the bags before)
    for name in ('fm4', 'na4'):
        col = 'ci.dte_wheel.%s' % name
        assert frame[col].iloc[-1] > frame[col].iloc[0] and trends[col]['slope'] > 0, (col, list(frame[col]))
    # the acceleration's only where it did not clip: the crack drives this bench's accelerometer onto the
    # DAQ rails (measured: 0.02 % of the samples of the first cracked bag, 0.1 % of the second), and a
    # clipped TSA's moments would be the clipping's; the bag's warnings say so
    saturated = frame['warnings'].str.contains('the accelerometer is saturated')
    accel = frame['ci.accel_wheel.fm4'] if 'ci.accel_wheel.fm4' in frame else pd.Series(float('nan'), frame.index)
    assert (accel.isna() == saturated).all(), (list(saturated), list(accel))
    for name in ('summary.md', 'summary.html', 'trend_best_tooth_defect_stiffness_loss.png'):
        assert (endurance['out'] / name).stat().st_size > 500, name
    assert 'ETA' in endurance['stdout'] and '%d/%d bags' % (N_BAGS, N_BAGS) in endurance['stdout']


def test_a_rerun_skips_what_is_done_and_a_bad_bag_is_recorded_with_its_reason(endurance, tmp_path):
    bad = tmp_path / 'bad_bag'
    bad.mkdir()
    (bad / 'metadata.yaml').write_text('not: a rosbag2 bag\n')
    before = results(endurance['out'])
    model = [f for f in os.listdir(endurance['out']) if f.startswith('model_calibrated_')][0]
    run = gear_bench('campaign', *endurance['bags'], str(bad), '--model', str(endurance['out'] / model),
                     '--workers', '1', '--out', str(endurance['out']), '--no-plots')
    assert run.returncode == 1, run.stdout + run.stderr          # a failed bag is reported
    assert '%d done before, 1 to do' % N_BAGS in run.stdout
    after = results(endurance['out'])
    assert set(before) < set(after) and len(after) == N_BAGS + 1
    frame = pd.read_csv(endurance['out'] / 'campaign.csv')
    failed = frame[frame['status'] == 'failed']
    assert list(failed['bag']) == [str(bad)] and str(bad) in failed['reason'].iloc[0], failed['reason'].iloc[0]
    assert (frame[frame['status'] == 'done']['bag'].tolist()) == endurance['bags']


def test_a_killed_campaign_resumes_and_does_every_bag_exactly_once(endurance, tmp_path):
    model = [f for f in os.listdir(endurance['out']) if f.startswith('model_calibrated_')][0]
    out = tmp_path / 'resumed'
    cmd = [sys.executable, '-m', 'gear_bench.cli', 'campaign', *endurance['bags'], '--model',
           str(endurance['out'] / model), '--workers', '2', '--out', str(out), '--no-plots']
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 300
    while not (out / 'results').is_dir() or not [f for f in os.listdir(out / 'results') if f.endswith('.json')]:
        assert time.monotonic() < deadline and proc.poll() is None, 'no result before the kill'
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)                      # the client and its cluster
    proc.wait()
    first = [f for f in os.listdir(out / 'results') if f.endswith('.json')]
    assert 1 <= len(first) < N_BAGS
    run = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout + run.stderr
    assert '%d done before' % len(first) in run.stdout
    assert len([f for f in os.listdir(out / 'results') if f.endswith('.json')]) == N_BAGS
    frame = pd.read_csv(out / 'campaign.csv')
    assert sorted(frame['bag']) == sorted(endurance['bags']) and frame['bag'].is_unique


def test_dask_scheduler_and_workers_with_a_worker_killed_mid_campaign(endurance, tmp_path):
    """`dask scheduler` + two `dask worker` processes on 127.0.0.1; one worker is SIGKILLed while it runs a bag."""
    dask_cli = os.path.join(os.path.dirname(sys.executable), 'dask')
    port = free_port()
    address = 'tcp://127.0.0.1:%d' % port
    env = dict(os.environ, PYTHONPATH=REPO)
    procs = [subprocess.Popen([dask_cli, 'scheduler', '--host', '127.0.0.1', '--port', str(port),
                               '--dashboard-address', ':0'], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        for i in range(2):
            procs.append(subprocess.Popen([dask_cli, 'worker', address, '--nthreads', '1', '--nworkers', '1',
                                           '--name', 'w%d' % i, '--no-nanny', '--dashboard-address', ':0'], env=env,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        model = [f for f in os.listdir(endurance['out']) if f.startswith('model_calibrated_')][0]
        out = tmp_path / 'on_scheduler'
        camp = subprocess.Popen([sys.executable, '-m', 'gear_bench.cli', 'campaign', *endurance['bags'], '--model',
                                 str(endurance['out'] / model), '--scheduler', address, '--out', str(out),
                                 '--no-plots'], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True)
        # kill worker w0 while the tasks run: the campaign has connected (results/ exists), no result is in yet
        deadline = time.monotonic() + 120
        while not (out / 'results').is_dir():
            assert time.monotonic() < deadline and camp.poll() is None, 'the campaign did not start'
            time.sleep(0.2)
        time.sleep(3.0)
        assert os.listdir(out / 'results') == []
        procs[1].kill()
        stdout, _ = camp.communicate(timeout=900)
        assert camp.returncode == 0, stdout
        assert 'to do on %s' % address in stdout
        frame = pd.read_csv(out / 'campaign.csv')
        assert sorted(frame['bag']) == sorted(endurance['bags']) and frame['bag'].is_unique
        assert (frame['status'] == 'done').all(), frame[['bag', 'status', 'reason']]
        assert len(os.listdir(out / 'results')) == N_BAGS
    finally:
        for p in procs:
            p.kill()
            p.wait()



def test_bags_with_one_start_time_still_get_their_reports_and_say_why_there_is_no_trend(tmp_path):
    """Four independent bags recorded at the same time: the table and reports are written, each trend
    column says why it has none (it ended in a LinAlgError traceback from linear_trend before)."""
    from gear_bench.campaign import COLUMNS, Campaign, linear_trend
    with pytest.raises(ValueError, match='no trend: every bag has the same 0'):
        linear_trend([0.0, 0.0, 0.0], [1.0, 2.0, 3.0])
    model = tmp_path / 'model.yaml'
    model.write_text('gear_pair: %s\n' % os.path.join(REPO, 'config', 'gear_pair.yaml'))
    campaign = Campaign(str(tmp_path / 'out'), str(model))
    rows = [dict({c: None for c in COLUMNS}, bag='b%d' % i, bag_index=i, bag_sha256='%064d' % i, status='done',
                 verdict='no_missing_effect', bag_time_s=0.0, pom_modulus_scale=1.0 + 0.01 * i,
                 pom_modulus_scale_sd=0.01, damping_ratio=0.3, dte_rms_error_m=1e-7, residual_to_floor_ratio=1.0)
            for i in range(4)]
    frame = pd.DataFrame(rows)
    campaign.write_table(frame)
    trends = campaign.write_reports(frame, figures=False)
    assert trends == {}
    summary = (tmp_path / 'out' / 'summary.md').read_text()
    assert '`pom_modulus_scale` | no trend: every bag has the same 0' in summary
    with open(tmp_path / 'out' / 'trends.json') as fh:
        assert 'no trend' in json.load(fh)['pom_modulus_scale']['reason']
    assert (tmp_path / 'out' / 'summary.html').stat().st_size > 200
