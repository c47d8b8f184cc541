"""gear_model: physics and analysis of the steel-POM gear pair (no ROS import), in three layers.

A module imports from its own layer and the layers before it, never after it
(test/test_layers.py):

physics/   the pair
    parameters       config/gear_pair.yaml, validated, units in every key
    geometry         involute geometry, contact ratio (Eqs. 3-4)
    materials        E(T) of the POM, flash temperature (Eqs. 1-2)
    stiffness        potential-energy tooth-pair stiffness (Eqs. 11-22)
    contact_extension  extended and premature contact of off-line meshing (Eqs. 5-10, 23-24)
    clearance        design and thermal backlash, the dead zone (Eqs. 26, 29)
    mesh             the pair stiffness table of an operating point
    model            GearPairModel (model files) and the PlantSpec the kernel integrates
    dynamics         Eq. 25/27, fixed-step RK4 compiled with numba
    reference        the same equations with solve_ivp (validation)
effects/   the catalogue and user effects (physics layer; kept at gear_model.effects, the surface
           user effect files import)
bench/     the bench around it
    actuators        servo drive (PLC speed loop, 5:1 reducer), powder brake, scenarios
    sensors          encoders, torque-speed meters, accelerometer, as the DAQ samples them
    bench_plant      the plant that follows the running load (nodes and offline bags)
    blocks           the 50 kHz block framing of the topic contract
    chain            the measurement chain an analysis compares through
analysis/  what a bench recorded
    signals          DTE, TSA, order spectra (small pure functions)
    condition_indicators  FM0, FM4, NA4, M6A, M8A, energy ratio, sidebands of a TSA
    orders           order maps of a speed sweep, the mesh mode they show
    streaming        the live analyzer (StreamingAnalyzer)
    measurement      a bag's channels, steady conditions, encoder zero
    replay           the model driven by the measurement, locked to the encoders
    signature        order-domain signatures and their floors
    residual         the whitened residual, nuisances profiled, discrepancy floor
    residual_map     where a residual lies, what leaves such a trace
    fitting          sweep, bounded least squares, priors, forms
    compare          model vs measurement, the report's figures
    calibration      the bench's values and chain from a healthy run
    diagnosis        which effect the model is missing
"""
