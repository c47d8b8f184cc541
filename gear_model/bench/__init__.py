"""The bench around the pair: actuators and sensors as the nodes run them; imports physics only.

actuators (servo drive, powder brake, scenarios) -> sensors (encoders, torque meters, accelerometer)
-> bench_plant (the plant that follows the running load) -> blocks (the 50 kHz block framing) ->
chain (the measurement chain an analysis compares through).
"""
