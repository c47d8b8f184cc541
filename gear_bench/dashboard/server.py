"""The dashboard's HTTP server: the page, its JSON state and a Server-Sent-Events stream.

Standard library only (``http.server``); used by the live dashboard node and
by the bag replay. Routes:

* ``GET /`` the page, ``GET /static/<file>`` its assets (gear_bench/dashboard/web/,
  vendored uPlot: no CDN, works offline);
* ``GET /api/state`` one snapshot (JSON), ``GET /api/stream`` the snapshots
  as Server-Sent Events at ``update_rate_hz``;
* ``POST /api/control`` ``{"drive_setpoint_rpm": x}`` or ``{"brake_setpoint_nm": x}``:
  only with ``allow_control``; the value goes to the bench as a setpoint topic
  message like any other publisher's (the drive's and brake's interlocks
  apply);
* ``POST /api/replay`` ``{"action": "play"|"pause"|"seek", "time_s": t}`` (bag replay only).

Safety: it binds 127.0.0.1 unless told otherwise; a request whose ``Host``
header is not the server's address or localhost is refused (a web page
elsewhere cannot reach it through DNS rebinding); control is refused unless
enabled; a malformed request (not JSON, NaN, unknown key, over 1 kB) is
answered 400, counted and dropped, never a crash. The counters are in every
snapshot (``server``).
"""
import http.server
import json
import math
import os
import socketserver
import threading
import time

__all__ = ['DashboardServer', 'WEB_DIR', 'CONTROL_KEYS', 'MAX_BODY_BYTES']

#: The page's files (shipped in the package).
WEB_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'web')
#: What POST /api/control accepts -> the setpoint topic it publishes on (relative to the namespace).
CONTROL_KEYS = {'drive_setpoint_rpm': 'drive/setpoint_rpm', 'brake_setpoint_nm': 'brake/setpoint_nm'}
#: Largest request body read [bytes].
MAX_BODY_BYTES = 1024
_TYPES = {'.html': 'text/html; charset=utf-8', '.js': 'text/javascript; charset=utf-8',
          '.css': 'text/css; charset=utf-8', '.png': 'image/png'}


def _reject_constant(name):
    raise ValueError('%s is not a number' % name)


class _Server(socketserver.ThreadingMixIn, http.server.HTTPServer):
    daemon_threads = True
    allow_reuse_address = True


class DashboardServer:
    """Serve ``state`` (a DashboardState) on ``host:port`` (module docstring).

    Parameters
    ----------
    state : gear_bench.dashboard.state.DashboardState
    host : str
        Address to bind (default 127.0.0.1: this machine only).
    port : int
        TCP port (0: any free port; see ``port`` after start).
    update_rate_hz : float
        Snapshots per second on the stream.
    control : callable or None
        ``control(topic, value)`` publishes a setpoint; None = read-only.
    replay : object or None
        Bag replay with ``play()``, ``pause()``, ``seek(time_s)`` and ``status()``.
    extra : callable or None
        ``extra() -> dict`` merged into every snapshot (e.g. the replay's position).
    """

    def __init__(self, state, host='127.0.0.1', port=8080, update_rate_hz=5.0, control=None, replay=None,
                 extra=None):
        self.state = state
        self.update_rate_hz = float(update_rate_hz)
        self.control = control
        self.replay = replay
        self.extra = extra
        self.counters = {'requests': 0, 'refused_requests': 0, 'malformed_requests': 0, 'setpoints_sent': 0,
                         'stream_clients': 0}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._httpd = _Server((host, port), self._handler_class())
        self.host, self.port = self._httpd.server_address[:2]
        self._thread = None

    # ---- life cycle -----------------------------------------------------
    def start(self):
        self._thread = threading.Thread(target=self._httpd.serve_forever, kwargs={'poll_interval': 0.2},
                                        name='dashboard-http', daemon=True)
        self._thread.start()
        return self

    def close(self):
        self._stop.set()
        self._httpd.shutdown()
        self._httpd.server_close()

    @property
    def url(self):
        return 'http://%s:%d/' % (self.host, self.port)

    def count(self, key, n=1):
        with self._lock:
            self.counters[key] += n

    def snapshot(self):
        doc = self.state.snapshot()
        with self._lock:
            doc['server'] = dict(self.counters, control=self.control is not None, replay=self.replay is not None,
                                 update_rate_hz=self.update_rate_hz)
        if self.extra is not None:
            doc.update(self.extra())
        return doc

    # ---- requests -------------------------------------------------------
    def _allowed_hosts(self):
        names = {'localhost', '127.0.0.1', '[::1]', str(self.host)}
        return {'%s:%d' % (n, self.port) for n in names} | names

    def _handler_class(self):
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            protocol_version = 'HTTP/1.1'
            server_version = 'gear_bench-dashboard'

            def log_message(self, fmt, *args):     # quiet: the counters say what happened
                pass

            def _send(self, code, body, ctype='application/json'):
                data = body if isinstance(body, bytes) else json.dumps(body).encode()
                self.send_response(code)
                self.send_header('Content-Type', ctype)
                self.send_header('Content-Length', str(len(data)))
                self.send_header('Cache-Control', 'no-store')
                self.send_header('X-Content-Type-Options', 'nosniff')
                self.end_headers()
                self.wfile.write(data)

            def _refuse(self, code, why, counter='refused_requests'):
                server.count(counter)
                self._send(code, {'error': why})

            def _checked(self):
                server.count('requests')
                if self.headers.get('Host', '') not in server._allowed_hosts():
                    self._refuse(403, 'Host %r is not this dashboard\'s address' % self.headers.get('Host'))
                    return False
                return True

            def do_GET(self):
                if not self._checked():
                    return
                path = self.path.split('?', 1)[0]
                if path in ('/', '/index.html'):
                    return self._file('index.html')
                if path.startswith('/static/'):
                    return self._file(path[len('/static/'):])
                if path == '/api/state':
                    return self._send(200, server.snapshot())
                if path == '/api/stream':
                    return self._stream()
                self._refuse(404, 'no such page: %s' % path)

            def _file(self, name):
                allowed = {os.path.relpath(os.path.join(d, f), WEB_DIR)
                           for d, _, files in os.walk(WEB_DIR) for f in files}
                if name not in allowed:          # no path outside the shipped assets
                    return self._refuse(404, 'no such file')
                with open(os.path.join(WEB_DIR, name), 'rb') as fh:
                    self._send(200, fh.read(), _TYPES.get(os.path.splitext(name)[1], 'application/octet-stream'))

            def _stream(self):
                self.send_response(200)
                self.send_header('Content-Type', 'text/event-stream')
                self.send_header('Cache-Control', 'no-store')
                self.end_headers()
                server.count('stream_clients')
                period = 1.0 / server.update_rate_hz
                try:
                    while not server._stop.is_set():
                        started = time.monotonic()
                        self.wfile.write(b'data: ' + json.dumps(server.snapshot()).encode() + b'\n\n')
                        self.wfile.flush()
                        server._stop.wait(max(period - (time.monotonic() - started), 0.0))
                except (BrokenPipeError, ConnectionResetError):
                    pass
                finally:
                    server.count('stream_clients', -1)
                    self.close_connection = True

            def _body(self):
                try:
                    length = int(self.headers.get('Content-Length', '0'))
                except ValueError:
                    length = -1
                if not 0 <= length <= MAX_BODY_BYTES:
                    raise ValueError('a JSON body of at most %d bytes with Content-Length' % MAX_BODY_BYTES)
                doc = json.loads(self.rfile.read(length).decode('utf-8'), parse_constant=_reject_constant)
                if not isinstance(doc, dict):
                    raise ValueError('a JSON object')
                return doc

            def do_POST(self):
                if not self._checked():
                    return
                path = self.path.split('?', 1)[0]
                if path == '/api/control':
                    return self._control()
                if path == '/api/replay' and server.replay is not None:
                    return self._replay()
                self._refuse(404, 'no such endpoint: %s' % path)

            def _control(self):
                if server.control is None:
                    return self._refuse(403, 'read-only dashboard: start it with --allow-control to send setpoints')
                try:
                    doc = self._body()
                    (key, value), = doc.items()
                    if key not in CONTROL_KEYS:
                        raise ValueError('one key of %s' % ', '.join(CONTROL_KEYS))
                    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                        raise ValueError('%s: a finite number' % key)
                except (ValueError, UnicodeDecodeError) as exc:
                    return self._refuse(400, 'malformed control request: %s' % exc, 'malformed_requests')
                server.control(CONTROL_KEYS[key], float(value))
                server.count('setpoints_sent')
                self._send(200, {'sent': {CONTROL_KEYS[key]: float(value)},
                                 'note': 'the drive and brake interlocks decide; see their status'})

            def _replay(self):
                try:
                    doc = self._body()
                    action = doc.get('action')
                    if action == 'play':
                        server.replay.play()
                    elif action == 'pause':
                        server.replay.pause()
                    elif action == 'seek':
                        t = doc.get('time_s')
                        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
                            raise ValueError('seek: time_s, a finite number of seconds')
                        server.replay.seek(float(t))
                    else:
                        raise ValueError("action: 'play', 'pause' or 'seek'")
                except (ValueError, UnicodeDecodeError) as exc:
                    return self._refuse(400, 'malformed replay request: %s' % exc, 'malformed_requests')
                self._send(200, server.replay.status())

            def do_PUT(self):
                self._checked() and self._refuse(405, 'method not allowed')

            do_DELETE = do_PATCH = do_PUT

        return Handler
