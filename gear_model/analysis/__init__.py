"""Analysis of what a bench recorded: imports physics and bench, never the reverse.

signals (pure functions: DTE, TSA, orders, spectra) -> condition_indicators (FM0, FM4, NA4, M6A, M8A,
energy ratio, sidebands of a TSA) -> orders (order maps of a sweep, its mesh mode) -> streaming (the live analyzer) -> measurement
(a bag's channels and steady conditions) -> replay (the model locked to the encoders) -> signature
(order domain, floors) -> residual (whitened, nuisances profiled, discrepancy floor) -> residual_map
(where a residual lies) -> fitting (sweep, least squares, priors) -> compare -> calibration -> diagnosis.
"""
