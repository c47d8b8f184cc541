"""Synthetic benches for tests and studies: benches drawn away from the model in values and forms
(drawn_bench) and endurance runs (endurance: a crack grows, the POM softens)."""
