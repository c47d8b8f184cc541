"""Stopping a test's process, in one place: a signal, then its stacks and SIGKILL if it does not end.

A process that is still running after its stop would run on into the next tests (its bench on the
same ROS domain); one that hangs must show why. Every node and ``gear-bench up`` print each
thread's stack on SIGUSR1 (faulthandler, node_common.run_node / the launcher).
"""
import signal
import subprocess
import time


def stop(proc, sig=signal.SIGINT, timeout_s=30.0):
    """Send ``sig`` (None: none, the process ends by itself) and wait ``timeout_s``; a process still
    running then gets SIGUSR1 (its stacks), 1 s later SIGKILL.

    Returns
    -------
    (exit code or 'hung', stdout, stderr)
        The output is '' where the process has no pipe.
    """
    if sig is not None and proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=timeout_s)
        return proc.returncode, out or '', err or ''
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGUSR1)
        time.sleep(1.0)
        proc.kill()
        out, err = proc.communicate(timeout=30)
        return 'hung', out or '', err or ''
