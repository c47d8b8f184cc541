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
