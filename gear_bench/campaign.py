"""Campaigns: compare and diagnose every bag of a test series on dask.distributed; one table, trends.

One task per bag (:func:`analyse_bag`: compare + diagnose against one model)
on a dask.distributed cluster: a LocalCluster sized to the machine, or an
existing scheduler (``dask scheduler`` / ``dask worker``, dask-jobqueue,
Kubernetes). The bags and the model stay where they are (a path every worker
can read); what moves is the path, the model file's text and the result rows
(a few kB per bag).

Incremental and fault-tolerant: a bag's result is keyed by the SHA-256 of
its files and of the model (the model file, its gear-pair file and its
effect files); a result already in ``OUT/results/`` is not recomputed. A bag
the analysis refuses (bad bag, bad input) is recorded as ``failed`` with the
reason; an unexpected error or a worker lost (dask retries the task on
another worker first, then gives up) likewise, and the rest go on. Results
are written by the client as each task completes, once per bag, so a killed
campaign resumes where it stopped and a task run twice after a worker death
is recorded once.

Outputs in OUT: ``campaign.csv`` and ``campaign.parquet`` (one row per bag
and operating condition: COLUMNS), ``summary.md`` and ``summary.html``,
``trend_<column>.png`` (each fitted parameter and error against the bag's
time with its 1-sigma band and a weighted linear trend).
"""
import glob
import hashlib
import json
import math
import os
import time

import numpy as np
import yaml

__all__ = ['analyse_bag', 'bag_digest', 'model_digest', 'bag_start_time_s', 'Campaign', 'linear_trend',
           'COLUMNS']

#: Leading columns of the table (then ``best.<effect>.<parameter>`` and ``..._sd`` of the best candidate).
COLUMNS = ('bag', 'bag_index', 'bag_sha256', 'model_sha256', 'bag_start_time_utc', 'bag_time_s', 'condition',
           'pinion_speed_rpm', 'input_torque_nm', 'status', 'verdict', 'effect', 'delta_bic',
           'dte_rms_error_m', 'dte_rms_error_after_m', 'dte_floor_m', 'accel_rms_error_m_s2',
           'residual_to_floor_ratio', 'pom_modulus_scale', 'pom_modulus_scale_sd', 'damping_ratio', 'damping_ratio_sd',
           'warnings', 'reason', 'wall_s')


def _sha256_files(paths):
    h = hashlib.sha256()
    for path in paths:
        h.update(os.path.basename(path).encode() + b'\0')
        with open(path, 'rb') as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b''):
                h.update(chunk)
    return h.hexdigest()


def bag_digest(bag):
    """SHA-256 of a bag directory's files (names and contents)."""
    files = sorted(p for p in glob.glob(os.path.join(bag, '*')) if os.path.isfile(p))
    if not files:
        raise FileNotFoundError('no bag at %s' % bag)
    return _sha256_files(files)


def model_digest(model_path, effects_dirs=()):
    """SHA-256 of a model file, the gear-pair file and effect files it names, and the ``--effects-dir`` files."""
    with open(model_path, encoding='utf-8') as fh:
        tree = yaml.safe_load(fh) or {}
    base = os.path.dirname(os.path.abspath(model_path))
    files = [model_path]
    if tree.get('gear_pair'):
        files.append(os.path.join(base, tree['gear_pair']))
    files += [os.path.join(base, f) for f in (tree.get('effect_files') or [])]
    for d in effects_dirs or ():
        files += sorted(glob.glob(os.path.join(d, '*.py')))
    return _sha256_files(files)


def bag_start_time_s(bag):
    """The bag's recording start (metadata.yaml) [s since the epoch], None if it was recorded in bench time."""
    try:
        with open(os.path.join(bag, 'metadata.yaml'), encoding='utf-8') as fh:
            info = yaml.safe_load(fh)['rosbag2_bagfile_information']
        ns = int(info['starting_time']['nanoseconds_since_epoch'])
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        return None
    return ns * 1e-9 if ns > 946684800 * 10**9 else None       # before 2000: bench time from 0


def analyse_bag(bag, model_path, effects_dirs=()):
    """compare + diagnose of one bag against one model: ``{'status', 'rows' | 'reason', 'wall_s'}``.

    Runs on a dask worker; reads the bag and the model from their paths. A bag
    or input the analysis refuses is ``status: failed`` with the one-line reason.
    """
    from gear_bench.analysis_inputs import InputError, load_inputs
    from gear_model.analysis.compare import compare
    from gear_model.analysis.diagnosis import diagnose
    from gear_model.physics.parameters import ParameterError
    started = time.monotonic()
    try:
        measurement, model, chain, _ = load_inputs(bag, model_path, None, effects_dirs)
        comparison = compare(measurement, model, chain)
        result = diagnose(measurement, model, chain, workers=1)     # the campaign runs bags in parallel
    except (InputError, ParameterError, FloatingPointError, OSError) as exc:
        return {'status': 'failed', 'reason': str(exc), 'wall_s': time.monotonic() - started}
    verdict = result.verdict
    best = result.candidates[0] if result.candidates else None
    chosen = next((c for c in result.candidates if c.name == verdict.get('effect')), None)
    rows = []
    for i, (cond, row) in enumerate(zip(comparison.conditions, result.conditions)):
        out = {'condition': i, 'pinion_speed_rpm': row['pinion_speed_rpm'], 'input_torque_nm': row['input_torque_nm'],
               'status': 'done', 'verdict': verdict['kind'], 'effect': verdict.get('effect'),
               'delta_bic': None if chosen is None else chosen.delta_bic,
               'dte_rms_error_m': cond.metrics['dte_rms_error_m'],
               'dte_rms_error_after_m': None if chosen is None or chosen.error_after is None
               else chosen.error_after['dte_rms_m'],
               'dte_floor_m': row['dte_floor_m'], 'accel_rms_error_m_s2': cond.metrics['accel_rms_error_m_s2'],
               'residual_to_floor_ratio': row['residual_to_floor_ratio'],
               'pom_modulus_scale': None if best is None else best.nuisance.get('pom_modulus_scale'),
               'pom_modulus_scale_sd': None if best is None else best.nuisance_uncertainty.get('pom_modulus_scale'),
               'damping_ratio': None if best is None else best.nuisance.get('gear_pair.damping_ratio'),
               'damping_ratio_sd': None if best is None
               else best.nuisance_uncertainty.get('gear_pair.damping_ratio'),
               'warnings': ' | '.join(result.warnings)}
        for tsa, values in cond.metrics['condition_indicators'].items():
            for name, value in values.items():
                out['ci.%s.%s' % (tsa, name)] = value
        if best is not None:
            out['best'] = best.name
            for k, v in best.parameters.items():
                out['best.%s.%s' % (best.name, k)] = v
                out['best.%s.%s_sd' % (best.name, k)] = best.uncertainty.get(k)
        rows.append(_plain(out))
    return {'status': 'done', 'rows': rows, 'wall_s': time.monotonic() - started}


#: The condition indicators the campaign trends (``ci.<tsa>.<indicator>`` columns; every indicator is in the table).
TRENDED_INDICATORS = ('fm0', 'fm4', 'na4', 'sideband_index')


def _campaign_na4(frame):
    """NA4 of each bag's condition against the mean residual variance of that condition over the bags up to
    it, in bag order (NA4's definition: runs 1..M); the columns hold each run's own NA4 until then."""
    variances = [c for c in frame.columns if c.startswith('ci.') and c.endswith('.residual_variance')]
    if not variances or 'condition' not in frame:
        return frame
    frame = frame.copy()
    for _, rows in frame.sort_values('bag_index', kind='stable').groupby('condition', sort=False):
        for var in variances:
            na4 = var[:-len('residual_variance')] + 'na4'
            own = rows[var].astype(float)
            ok = own.notna()
            reference = own[ok].cumsum() / np.arange(1, ok.sum() + 1)
            frame.loc[reference.index, na4] = rows.loc[reference.index, na4].astype(float) * (
                own[ok] / reference) ** 2
    return frame


def _plain(d):
    out = {}
    for k, v in d.items():
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, float) and not math.isfinite(v):
            v = None
        out[k] = v
    return out


def linear_trend(x, y, sd=None):
    """Weighted least-squares line ``y = a + b x``: ``(a, b, se_a, se_b)``.

    Weights ``1/sd^2`` (unweighted without ``sd``); the standard errors are
    scaled by the Birge ratio ``sqrt(chi2/dof)`` when the scatter exceeds the
    stated uncertainties (model bias, drift within a bag), never shrunk by it.
    ValueError (saying why) when ``x`` holds fewer than two distinct values.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    if np.unique(x).size < 2:
        raise ValueError('no trend: every bag has the same %s' % ('x' if x.size == 0 else '%g' % x[0]))
    w = np.ones_like(y) if sd is None else 1.0 / np.maximum(np.asarray(sd, float), 1e-300) ** 2
    A = np.column_stack([np.ones_like(x), x])
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    coef = cov @ (A.T @ (w * y))
    dof = max(len(y) - 2, 1)
    chi2 = float(np.sum(w * (y - A @ coef) ** 2))
    scale = max(chi2 / dof, 1.0) if sd is not None else chi2 / dof
    se = np.sqrt(np.diag(cov) * scale)
    return float(coef[0]), float(coef[1]), float(se[0]), float(se[1])


class Campaign:
    """The state of one campaign directory (module docstring).

    Parameters
    ----------
    out_dir : str
        Results, table and reports.
    model_path : str
        The model every bag is compared with.
    effects_dirs : sequence of str
    """

    def __init__(self, out_dir, model_path, effects_dirs=()):
        self.out_dir = os.path.abspath(out_dir)
        self.results_dir = os.path.join(self.out_dir, 'results')
        os.makedirs(self.results_dir, exist_ok=True)
        self.model_path = os.path.abspath(model_path)
        self.effects_dirs = tuple(os.path.abspath(d) for d in effects_dirs)
        self.model_sha256 = model_digest(self.model_path, self.effects_dirs)

    def result_path(self, bag_sha256):
        return os.path.join(self.results_dir, '%s_%s.json' % (bag_sha256[:24], self.model_sha256[:24]))

    def done(self, bag_sha256):
        """The stored result of a bag with this model, or None."""
        path = self.result_path(bag_sha256)
        if not os.path.isfile(path):
            return None
        with open(path, encoding='utf-8') as fh:
            return json.load(fh)

    def store(self, bag, bag_index, bag_sha256, result):
        """Write a bag's result atomically (once: an existing result is kept)."""
        path = self.result_path(bag_sha256)
        if os.path.exists(path):
            return False
        doc = dict(result, bag=os.path.abspath(bag), bag_index=bag_index, bag_sha256=bag_sha256,
                   model_sha256=self.model_sha256, bag_start_time_s=bag_start_time_s(bag))
        tmp = path + '.tmp%d' % os.getpid()
        with open(tmp, 'w', encoding='utf-8') as fh:
            json.dump(doc, fh)
        os.replace(tmp, path)
        return True

    def table(self, bags):
        """pandas DataFrame: one row per bag (in ``bags`` order) and condition (COLUMNS first)."""
        import pandas as pd
        rows = []
        starts = []
        for index, (bag, digest) in enumerate(bags):
            doc = self.done(digest)
            if doc is None:
                continue
            start = doc.get('bag_start_time_s')
            starts.append(start)
            base = {'bag': doc['bag'], 'bag_index': index, 'bag_sha256': digest, 'model_sha256': self.model_sha256,
                    'bag_start_time_utc': None if start is None else time.strftime(
                        '%Y-%m-%dT%H:%M:%SZ', time.gmtime(start)), '_start': start, 'wall_s': doc.get('wall_s')}
            if doc['status'] == 'done':
                rows += [dict(base, **r) for r in doc['rows']]
            else:
                rows.append(dict(base, status='failed', reason=doc.get('reason')))
        frame = pd.DataFrame(rows)
        if frame.empty:
            return pd.DataFrame(columns=list(COLUMNS))
        known = [s for s in frame['_start'] if s is not None and not (isinstance(s, float) and math.isnan(s))]
        t0 = min(known) if known and len(known) == len(frame) else None
        frame['bag_time_s'] = [None if t0 is None else s - t0 for s in frame['_start']]
        frame = _campaign_na4(frame.drop(columns=['_start']))
        for c in COLUMNS:
            if c not in frame:
                frame[c] = None
        rest = sorted(c for c in frame.columns if c not in COLUMNS)
        return frame[list(COLUMNS) + rest]

    def write_table(self, frame):
        """``campaign.csv`` and ``campaign.parquet``; their paths."""
        csv = os.path.join(self.out_dir, 'campaign.csv')
        parquet = os.path.join(self.out_dir, 'campaign.parquet')
        frame.to_csv(csv, index=False)
        frame.astype({c: 'object' for c in frame.columns if frame[c].dtype == object}).to_parquet(parquet, index=False)
        return csv, parquet

    def write_reports(self, frame, figures=True):
        """``summary.md``, ``summary.html`` and the trend plots; the trends as a dict."""
        done = frame[frame['status'] == 'done'] if len(frame) else frame
        x_name = 'bag_time_s' if len(done) and done['bag_time_s'].notna().all() else 'bag_index'
        trends, no_trend = {}, {}
        columns = [c for c in frame.columns if c.startswith('best.') and not c.endswith('_sd')
                   and frame[c].notna().sum() >= 2 and not c.endswith('wheel_tooth')]
        columns += ['pom_modulus_scale', 'damping_ratio', 'dte_rms_error_m', 'residual_to_floor_ratio']
        columns += [c for c in frame.columns if c.startswith('ci.') and c.rsplit('.', 1)[1] in TRENDED_INDICATORS]
        for col in columns:
            sub = done[done[col].notna()] if col in done else done.iloc[0:0]
            if len(sub) < 3:
                if len(sub):
                    no_trend[col] = 'no trend: %d analysed row(s), a trend needs 3' % len(sub)
                continue
            sd = sub[col + '_sd'].astype(float).values if col + '_sd' in sub and sub[col + '_sd'].notna().all() \
                else None
            try:
                a, b, se_a, se_b = linear_trend(sub[x_name].astype(float), sub[col].astype(float), sd)
            except ValueError as exc:
                no_trend[col] = '%s (%s: give bags recorded at different times, or see them by bag_index)' % (
                    exc, x_name)
                continue
            trends[col] = {'x': x_name, 'intercept': a, 'slope': b, 'intercept_se': se_a, 'slope_se': se_b,
                           'n': int(len(sub))}
            if figures:
                self._plot(sub, x_name, col, sd, trends[col])
        n_bags = frame['bag_sha256'].nunique() if len(frame) else 0
        failed = frame[frame['status'] == 'failed'] if len(frame) else frame
        verdicts = done.drop_duplicates('bag_sha256')['verdict'].value_counts().to_dict() if len(done) else {}
        md = ['# Campaign summary', '', 'model: `%s` (sha256 %s)' % (self.model_path, self.model_sha256[:12]),
              '', '%d bags: %d analysed, %d failed; verdicts: %s' % (
                  n_bags, done['bag_sha256'].nunique() if len(done) else 0,
                  failed['bag_sha256'].nunique() if len(failed) else 0,
                  ', '.join('%s %d' % kv for kv in verdicts.items()) or 'none'), '',
              '## Trends (weighted least squares against %s; 1-sigma, scaled by the Birge ratio)' % x_name, '',
              '| column | slope [per %s] | intercept | n | plot |' % ('s' if x_name == 'bag_time_s' else 'bag'),
              '|---|---|---|---|---|']
        for col, t in trends.items():
            md.append('| `%s` | %.4g +- %.2g | %.4g +- %.2g | %d | ![](trend_%s.png) |' % (
                col, t['slope'], t['slope_se'], t['intercept'], t['intercept_se'], t['n'], _safe(col)))
        for col, reason in no_trend.items():
            md.append('| `%s` | %s | | | |' % (col, reason))
        if len(failed):
            md += ['', '## Failed bags', '']
            md += ['- `%s`: %s' % (r['bag'], r['reason']) for _, r in failed.iterrows()]
        with open(os.path.join(self.out_dir, 'summary.md'), 'w', encoding='utf-8') as fh:
            fh.write('\n'.join(md) + '\n')
        html = ['<html><head><meta charset="utf-8"><title>campaign</title></head><body>',
                '<pre>%s</pre>' % '\n'.join(md[:6]).replace('<', '&lt;')]
        html += ['<h3>%s</h3><p>slope %.4g &plusmn; %.2g</p><img src="trend_%s.png">' % (
            col, t['slope'], t['slope_se'], _safe(col)) for col, t in trends.items()]
        html.append(frame.to_html(index=False, na_rep=''))
        with open(os.path.join(self.out_dir, 'summary.html'), 'w', encoding='utf-8') as fh:
            fh.write('\n'.join(html) + '</body></html>\n')
        with open(os.path.join(self.out_dir, 'trends.json'), 'w', encoding='utf-8') as fh:
            json.dump(dict(trends, **{col: {'x': x_name, 'reason': r} for col, r in no_trend.items()}), fh, indent=1)
        return trends

    def _plot(self, sub, x_name, col, sd, trend):
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        x, y = sub[x_name].astype(float).values, sub[col].astype(float).values
        fig, ax = plt.subplots(figsize=(6, 3.2))
        if sd is not None:
            ax.fill_between(x, y - sd, y + sd, alpha=0.3, label='1 sigma')
            ax.errorbar(x, y, yerr=sd, fmt='o', ms=3)
        else:
            ax.plot(x, y, 'o', ms=3)
        xx = np.linspace(x.min(), x.max(), 50)
        ax.plot(xx, trend['intercept'] + trend['slope'] * xx, '-', label='trend %.3g +- %.2g' % (
            trend['slope'], trend['slope_se']))
        ax.set_xlabel(x_name)
        ax.set_ylabel(col)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(os.path.join(self.out_dir, 'trend_%s.png' % _safe(col)), dpi=80)
        plt.close(fig)


def _safe(name):
    return ''.join(ch if ch.isalnum() or ch in '_-' else '_' for ch in name)
