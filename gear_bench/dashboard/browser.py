"""Headless Chromium driven through the DevTools protocol: what the dashboard drew.

Used by the dashboard's browser tests and ``gear-bench benchmark bench
--dashboard``. Needs the ``chromium`` executable (Debian package; scripts/
test.sh installs it when missing) and ``websockets``.
"""
import asyncio
import http.client
import json
import shutil
import socket
import subprocess
import tempfile
import time

import websockets

__all__ = ['Browser', 'chromium_path', 'free_port']


def chromium_path():
    """The Chromium executable on the PATH, or None."""
    return shutil.which('chromium') or shutil.which('chromium-browser')


def free_port():
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


class Browser:
    """Headless Chromium showing ``url``; ``evaluate`` runs JavaScript in the page."""

    def __init__(self, url, profile_parent=None, timeout_s=30.0):
        exe = chromium_path()
        if exe is None:
            raise RuntimeError('chromium is not installed (apt-get install chromium; scripts/test.sh does it)')
        self.port = free_port()
        self.profile = tempfile.mkdtemp(prefix='chromium_', dir=profile_parent)
        self.proc = subprocess.Popen([exe, '--headless=new', '--no-sandbox', '--disable-gpu', '--no-first-run',
                                      '--user-data-dir=' + self.profile, '--remote-debugging-port=%d' % self.port,
                                      '--window-size=1400,1800', url],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + timeout_s
        target = None
        while target is None:
            if time.monotonic() > deadline:
                self.close()
                raise RuntimeError('chromium did not open its DevTools port within %g s' % timeout_s)
            target = self._page_target()
            time.sleep(0.2)
        self.ws_url = target['webSocketDebuggerUrl']
        self.msg_id = 0

    def _page_target(self):
        try:
            conn = http.client.HTTPConnection('127.0.0.1', self.port, timeout=2)
            conn.request('GET', '/json')
            pages = [t for t in json.loads(conn.getresponse().read()) if t.get('type') == 'page']
            return pages[0] if pages else None
        except (OSError, ValueError):
            return None

    def call(self, method, **params):
        """One DevTools command; its reply."""
        async def go():
            async with websockets.connect(self.ws_url, max_size=None) as ws:
                self.msg_id += 1
                await ws.send(json.dumps({'id': self.msg_id, 'method': method, 'params': params}))
                while True:
                    reply = json.loads(await asyncio.wait_for(ws.recv(), 30))
                    if reply.get('id') == self.msg_id:
                        return reply
        return asyncio.run(go())

    def evaluate(self, expression):
        """The value of a JavaScript expression in the page (JSON-serialisable)."""
        reply = self.call('Runtime.evaluate', expression=expression, returnByValue=True)
        return reply['result']['result'].get('value')

    def screenshot(self, path):
        """Save the page as PNG."""
        import base64
        with open(path, 'wb') as fh:
            fh.write(base64.b64decode(self.call('Page.captureScreenshot', format='png')['result']['data']))

    def pids(self):
        """The browser's processes: itself and all its descendants (zygote, renderer, GPU, utility)."""
        found, todo = [], [self.proc.pid]
        while todo:
            pid = todo.pop()
            found.append(pid)
            out = subprocess.run(['pgrep', '-P', str(pid)], capture_output=True, text=True).stdout.split()
            todo.extend(int(p) for p in out)
        return found

    def close(self):
        self.proc.kill()
        self.proc.wait()
        shutil.rmtree(self.profile, ignore_errors=True)
