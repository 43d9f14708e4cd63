"""Floor 3, the closed loops: the continuous loop (`simulate`, `rollout`), its solver
options, the sampled-data loop, discrete-time controllers and their export. Loops take
objects (plants, controllers, references), never names, and never print."""
