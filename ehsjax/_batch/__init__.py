"""Floor 4, work over many loops: sweeps (checkpointed, distributed), Monte Carlo, tuning (plain and robust),
generalisation checks, scenario certificates, falsification and sample-rate search,
all batched on the loops of floor 3."""
