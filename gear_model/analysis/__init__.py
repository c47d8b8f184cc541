"""Analysis of what a bench recorded: imports physics and bench, never the reverse.

signals (pure functions: DTE, TSA, orders, spectra) -> streaming (the live analyzer) -> measurement
(a bag's channels and steady conditions) -> replay (the model locked to the encoders) -> signature
(order domain, floors) -> residual (whitened, nuisances profiled, discrepancy floor) -> residual_map
(where a residual lies) -> fitting (sweep, least squares, priors) -> compare -> calibration -> diagnosis.
"""
