"""One ROS 2 node per file; each module has main().

The node lists, in one place (setup.py, the launcher, the launch file, the
params-file check and the tests read them from here).
"""

#: Every node of the package: one module here each, one executable each (setup.py).
NODES = ('servo_drive', 'brake', 'gear_pair', 'encoders', 'torque_meters', 'accelerometer', 'analyzer', 'recorder',
         'dashboard', 'foxglove_bridge')
#: The bench suite `gear-bench up` and launch/bench.launch.py start (recorder, dashboard and bridge on request).
SUITE = ('servo_drive', 'brake', 'encoders', 'torque_meters', 'accelerometer', 'analyzer', 'gear_pair')
#: The nodes config/bench.yaml has sections for (a section matching none of them is reported).
BENCH_NODES = ('gear_pair', 'servo_drive', 'brake', 'encoders', 'torque_meters', 'accelerometer', 'analyzer',
               'recorder')


def _stop_quietly_while_starting():
    """In a node's process, a Ctrl-C before the node is up (its modules take 2-3 s to import) ends it
    with one line and exit code 0, as a Ctrl-C of a running node does, instead of a KeyboardInterrupt
    traceback. Installed here, before the node module's imports; ``run_node`` then installs its own
    handling. A node's process: ``--ros-args`` on its command line, or a node executable's name."""
    import os
    import signal
    import sys
    if '--ros-args' not in sys.argv and os.path.basename(sys.argv[0]) not in NODES:
        return
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return          # SIGINT ignored (a background job) or handled already: leave it

    def stop(signum, frame):
        os.write(2, b'stopped by SIGINT while starting, before the node was up\n')
        os._exit(0)
    signal.signal(signal.SIGINT, stop)


_stop_quietly_while_starting()
