// gear_bench dashboard: draws the snapshots of /api/stream (gear_bench/dashboard_state.py) with uPlot.
// window.dashboard holds what was drawn (for the browser tests and the curious).
'use strict';

const dashboard = window.dashboard = {
  updates: 0, draws: 0, snapshot: null, latencies_s: [], markers: {}, errors: 0,
  axes: {dte: 'time', spectrum: {dte: 'frequency', accel: 'frequency'}},
};

const WIDTH = () => Math.max(480, Math.floor(document.querySelector('main').clientWidth / 2) - 40);
const plots = {};

// engineering notation with an SI prefix: eng(1.23e-6, 'm') = '1.23 µm'
const PREFIXES = {'-18': 'a', '-15': 'f', '-12': 'p', '-9': 'n', '-6': 'µ', '-3': 'm', '0': '', '3': 'k', '6': 'M', '9': 'G'};
function eng(v, unit, digits) {
  if (v === null || v === undefined || Number.isNaN(v)) return '-';
  if (typeof v !== 'number') return String(v);
  const u = unit || '';
  if (v === 0 || !Number.isFinite(v)) return String(v) + (u ? ' ' + u : '');
  const exp = Math.max(-18, Math.min(9, 3 * Math.floor(Math.log10(Math.abs(v)) / 3)));
  const prefixed = u && u !== '1' && u !== '%' && u !== 'rpm' && u !== 'dB';
  if (!prefixed) return Number(v).toPrecision(digits || 3) + (u && u !== '1' ? ' ' + u : '');
  return (v / 10 ** exp).toPrecision(digits || 3) + ' ' + PREFIXES[String(exp)] + u;
}
// the unit a key names by its suffix (docs: units in every key), and the name without it
const UNIT_SUFFIXES = [['_m_s2', 'm/s²'], ['_m2_s4', 'm²/s⁴'], ['_m2', 'm²'], ['_nm', 'N m'], ['_n_m', 'N m'],
  ['_rpm', 'rpm'], ['_hz', 'Hz'], ['_pct', '%'], ['_ns', 'ns'], ['_s', 's'], ['_m', 'm']];
function unitOf(key) {
  for (const [suffix, unit] of UNIT_SUFFIXES) {
    if (key.endsWith(suffix)) return [key.slice(0, -suffix.length), unit];
  }
  return [key, ''];
}
// y labels of SI values of any magnitude (DTE in m is ~1e-5), in engineering notation
const siValues = (unit) => (u, vals) => vals.map((v) => eng(v, unit));

function makePlot(id, series, opts, unit) {
  const el = document.getElementById(id);
  const o = Object.assign({width: id === 'dte-plot' ? WIDTH() * 2 : WIDTH(), height: 220,
    scales: {x: {time: false}}, series: [{label: 'x'}].concat(series), legend: {live: false},
    axes: [{label: 'time since start [s]'}, {values: siValues(unit), size: 80}]}, opts || {});
  plots[id] = new uPlot(o, [[]].concat(series.map(() => [])), el);
  return plots[id];
}

// vertical markers: fm harmonics (solid) and shaft-order sidebands (dashed), from dashboard.markers[key]
function markerHook(key) {
  return (u) => {
    const m = dashboard.markers[key];
    if (!m) return;
    const scale = dashboard.axes.spectrum[key] === 'order' ? 1 / m.fm : 1;
    const ctx = u.ctx;
    ctx.save();
    ctx.beginPath();
    ctx.rect(u.bbox.left, u.bbox.top, u.bbox.width, u.bbox.height);
    ctx.clip();
    const line = (f, color, dash) => {
      const x = u.valToPos(f * scale, 'x', true);
      ctx.strokeStyle = color; ctx.setLineDash(dash); ctx.lineWidth = 1;
      ctx.beginPath(); ctx.moveTo(x, u.bbox.top); ctx.lineTo(x, u.bbox.top + u.bbox.height); ctx.stroke();
    };
    m.sidebands_hz.forEach((f) => line(f, 'rgba(230,120,0,0.6)', [4, 4]));
    m.mesh_hz.forEach((f) => line(f, 'rgba(200,0,0,0.8)', []));
    ctx.restore();
  };
}

// log axis: a label at each decade only (uPlot puts a split at every 1..9 x 10^k)
const decadeValues = (u, vals) => vals.map((v) => Math.abs(Math.log10(v) - Math.round(Math.log10(v))) < 1e-6
  ? v.toExponential(0) : '');

function spectrumPlot(id, key, unit) {
  return makePlot(id, [{label: key + ' [' + unit + ']', stroke: key === 'dte' ? '#1565c0' : '#6a1b9a', width: 1}],
    {hooks: {draw: [markerHook(key)]}, scales: {x: {time: false}, y: {distr: 3}},
     axes: [{}, {values: decadeValues, size: 60}]});
}

function init() {
  makePlot('dte-plot', [{label: 'measured DTE [m]', stroke: '#1565c0', width: 1},
                        {label: 'model DTE [m]', stroke: '#e65100', width: 1}], null, 'm');
  spectrumPlot('dte-spectrum', 'dte', 'm');
  spectrumPlot('accel-spectrum', 'accel', 'm/s^2');
  makePlot('speed-plot', [{label: 'pinion speed [rpm]', stroke: '#1565c0'},
                          {label: 'speed setpoint [rpm]', stroke: '#2e7d32', dash: [6, 4]}]);
  makePlot('torque-plot', [{label: 'input torque [N m]', stroke: '#1565c0'},
                           {label: 'output torque [N m]', stroke: '#6a1b9a'},
                           {label: 'brake setpoint [N m]', stroke: '#2e7d32', dash: [6, 4]}]);
  makePlot('residual-plot', [{label: 'residual RMS [m]', stroke: '#c62828', spanGaps: true,
                              points: {show: true, size: 4}}], null, 'm');
  const colors = ['#1565c0', '#2e7d32', '#6a1b9a', '#c62828', '#ef6c00', '#00838f', '#5d4037', '#455a64'];
  makePlot('order-plot', colors.map((c, i) => ({label: (i + 1) + ' fm [m/s²]', stroke: c, width: 1, spanGaps: true})),
    {scales: {x: {time: false}, y: {distr: 3}}, axes: [{label: 'pinion speed [rpm]'}, {values: decadeValues, size: 60}]});
  document.getElementById('dte-axis').onchange = (e) => { dashboard.axes.dte = e.target.value; redraw(); };
  document.querySelectorAll('.spectrum-axis').forEach((s) => {
    s.onchange = (e) => { dashboard.axes.spectrum[e.target.dataset.key] = e.target.value; redraw(); };
  });
  document.getElementById('drive-form').onsubmit = (e) => send(e, 'drive_setpoint_rpm', 'drive-setpoint');
  document.getElementById('brake-form').onsubmit = (e) => send(e, 'brake_setpoint_nm', 'brake-setpoint');
  document.getElementById('play').onclick = () => replay({action: 'play'});
  document.getElementById('pause').onclick = () => replay({action: 'pause'});
  document.getElementById('seek').onchange = (e) => replay({action: 'seek', time_s: parseFloat(e.target.value)});
  connect();
}

function post(url, body) {
  return fetch(url, {method: 'POST', headers: {'Content-Type': 'application/json'}, body: JSON.stringify(body)})
    .then((r) => r.json().then((j) => ({status: r.status, body: j})));
}

function send(e, key, inputId) {
  e.preventDefault();
  const body = {}; body[key] = parseFloat(document.getElementById(inputId).value);
  post('/api/control', body).then((r) => {
    document.getElementById('control-reply').textContent = r.status + ': ' + JSON.stringify(r.body);
  });
}

function replay(body) { post('/api/replay', body); }

function connect() {
  const source = new EventSource('/api/stream');
  const badge = document.getElementById('connection');
  source.onopen = () => { badge.textContent = 'live'; badge.className = 'badge OK'; };
  source.onerror = () => { badge.textContent = 'disconnected'; badge.className = 'badge ERROR'; };
  source.onmessage = (ev) => {
    try {
      dashboard.snapshot = JSON.parse(ev.data);
      dashboard.updates += 1;
      redraw();
    } catch (err) {
      dashboard.errors += 1;
      console.error(err);
    }
  };
}

function num(v, digits) { return (v === null || v === undefined || Number.isNaN(v)) ? '-' : Number(v).toPrecision(digits || 4); }

// seconds since the first sample the dashboard saw (bench time), for every time axis and label
function sinceStart(s, t) { return (t === null || t === undefined || s.start_time_s === null) ? null : t - s.start_time_s; }

const INDICATORS = ['fm0', 'fm4', 'na4', 'm6a', 'm8a', 'energy_ratio', 'sideband_level_factor', 'sideband_index_m',
  'sideband_index_m_s2'];

function drawIndicators(s) {
  const table = document.getElementById('indicators');
  table.innerHTML = '';
  const tsas = Object.keys(s.indicators || {});
  document.getElementById('indicators-section').hidden = !tsas.length;
  if (!tsas.length) return;
  const head = table.insertRow();
  ['TSA', 'FM0', 'FM4', 'NA4', 'M6A', 'M8A', 'energy ratio', 'SB level', 'SB index'].forEach((h) => {
    const th = document.createElement('th'); th.textContent = h; head.appendChild(th);
  });
  tsas.forEach((tsa) => {
    const v = s.indicators[tsa];
    const row = table.insertRow();
    row.insertCell().textContent = tsa.replace('_', ' / ');
    INDICATORS.forEach((k) => {
      if (!(k in v)) return;
      const [, unit] = unitOf(k);
      row.insertCell().textContent = eng(v[k], k.startsWith('sideband_index') ? unit : '1');
    });
  });
}

function markers(key, s, spectrum) {
  const v = s.metrics.values || {};
  const fm = spectrum.mesh_frequency_hz || v.mesh_frequency_from_encoder_hz;
  const fp = v.pinion_frequency_hz;
  if (!(fm > 0) || !(fp > 0)) { delete dashboard.markers[key]; return; }
  const fw = s.teeth ? fp * s.teeth[0] / s.teeth[1] : null;
  const fmax = spectrum.f0_hz + spectrum.df_hz * (spectrum.amplitude.length - 1);
  const mesh = [], side = [];
  for (let k = 1; k * fm <= fmax; k++) {
    mesh.push(k * fm);
    if (k <= 3) [fp, fw].forEach((f) => { if (f) { side.push(k * fm - f, k * fm + f); } });
  }
  dashboard.markers[key] = {fm: fm, mesh_hz: mesh, sidebands_hz: side};
}

function redraw() {
  const s = dashboard.snapshot;
  if (!s) return;
  const elapsed = sinceStart(s, s.bench_time_s);
  document.getElementById('bench-time').textContent = elapsed === null ? '-' : elapsed.toFixed(2);
  document.getElementById('clock-time').textContent = (s.clock === 'wall' && s.bench_time_s)
    ? new Date(s.bench_time_s * 1000).toISOString().slice(11, 19) + ' UTC' : '';
  document.getElementById('updates').textContent = dashboard.updates;
  // DTE trace
  const dte = s.dte;
  const x = dashboard.axes.dte === 'angle' && dte.pinion_angle_rad.length ? dte.pinion_angle_rad
    : dte.t_s.map((t) => sinceStart(s, t));
  plots['dte-plot'].setData([x, dte.dte_m, dte.predicted_dte_m || dte.t_s.map(() => null)]);
  // spectra
  [['dte', 'dte-spectrum'], ['accel', 'accel-spectrum']].forEach(([key, id]) => {
    const sp = s.spectra[key];
    if (!sp) return;
    markers(key, s, sp);
    const m = dashboard.markers[key];
    const order = dashboard.axes.spectrum[key] === 'order' && m;
    const f = sp.amplitude.map((_, i) => (sp.f0_hz + i * sp.df_hz) / (order ? m.fm : 1));
    plots[id].setData([f.slice(1), sp.amplitude.slice(1).map((a) => Math.max(a, 1e-15))]);
  });
  const se = s.series;
  const ts = se.t_s.map((t) => sinceStart(s, t));
  plots['speed-plot'].setData([ts, se.pinion_speed_rpm, se.speed_setpoint_rpm]);
  plots['torque-plot'].setData([ts, se.input_torque_nm, se.output_torque_nm, se.brake_setpoint_nm]);
  plots['residual-plot'].setData([ts, se.residual_rms_m]);
  // live order-vs-speed track: the acceleration's mesh harmonics against the pinion speed (sorted by speed)
  const track = s.order_track || {pinion_speed_rpm: [], amplitude_m_s2: []};
  const idx = track.pinion_speed_rpm.map((_, i) => i).sort((a, b) => track.pinion_speed_rpm[a] - track.pinion_speed_rpm[b]);
  plots['order-plot'].setData([idx.map((i) => track.pinion_speed_rpm[i])].concat(
    track.amplitude_m_s2.map((a) => idx.map((i) => (a[i] > 0 ? a[i] : null)))));
  const speeds = track.pinion_speed_rpm;
  document.getElementById('order-section').hidden = !(speeds.length > 1 && Math.max(...speeds) - Math.min(...speeds) > 20);
  drawIndicators(s);
  document.getElementById('residual-section').hidden = !se.residual_rms_m.some((v) => v !== null);
  // statuses, metrics, alarms
  const st = document.getElementById('statuses');
  st.innerHTML = '';
  const all = Object.assign({}, s.status, {analyzer: s.metrics});
  Object.keys(all).sort().forEach((name) => {
    const b = document.createElement('span');
    b.className = 'badge ' + all[name].level;
    b.id = 'status-' + name;
    b.title = all[name].message;
    b.textContent = name + ': ' + all[name].message;
    st.appendChild(b);
  });
  const table = document.getElementById('metrics');
  table.innerHTML = '';
  Object.entries(s.metrics.values || {}).forEach(([k, v]) => {
    const row = table.insertRow();
    const [name, unit] = unitOf(k);
    row.insertCell().textContent = name;
    row.insertCell().textContent = v === null ? '-' : (k === 'newest_sample_ns' ? String(v)
      : (typeof v === 'number' ? eng(v, unit) : String(v)));
  });
  const ul = document.getElementById('alarms');
  ul.innerHTML = '';
  s.alarms.slice().reverse().forEach((a) => {
    const li = document.createElement('li');
    li.className = a.message.startsWith('refused') ? 'refusal' : a.level;
    const at = sinceStart(s, a.t_s);
    li.textContent = (at === null ? '-' : at.toFixed(2)) + ' s ' + a.source + ' ' + a.level + ': ' + a.message;
    ul.appendChild(li);
  });
  document.getElementById('control').hidden = !s.server.control;
  document.getElementById('replay').hidden = !s.server.replay;
  if (s.replay) {
    const seek = document.getElementById('seek');
    seek.min = s.replay.start_s; seek.max = s.replay.end_s;
    if (document.activeElement !== seek) seek.value = s.replay.position_s;
    document.getElementById('position').textContent = num(s.replay.position_s, 5) + (s.replay.playing ? ' (playing)' : ' (paused)');
  }
  // real time: acquisition -> drawn (the newest sample's bench time is this machine's clock);
  // lockstep: the dashboard's reception of the newest block -> drawn
  requestAnimationFrame(() => {
    dashboard.draws += 1;
    const since = s.clock === 'wall' ? s.bench_time_s : (s.clock === 'sim' ? s.received_wall_time_s : null);
    if (since !== null && since !== undefined) {
      const latency = Date.now() / 1000 - since;
      dashboard.latencies_s.push(latency);
      if (dashboard.latencies_s.length > 1000) dashboard.latencies_s.shift();
      document.getElementById('latency').textContent = num(latency, 3);
    }
  });
}

window.addEventListener('load', init);
