"""The physics of the steel-POM pair (the paper's model and its effects): imports nothing from the layers above.

parameters (config/gear_pair.yaml, validated) -> geometry (Eqs. 3-4) -> materials (Eqs. 1-2) ->
stiffness (Eqs. 11-22) -> contact_extension (Eqs. 5-10, 23-24) -> clearance (Eqs. 26, 29) -> mesh (the
pair stiffness table) -> gear_model.effects (the catalogue and user effects) -> model (GearPairModel,
PlantSpec) -> dynamics (Eq. 25/27, numba RK4) / reference (solve_ivp).
"""
