"""Floor 0, the core: the laws and helpers everything else builds on (RBF networks, the
NDSO, command filters and the backstepping recursion, smoothed powers, references,
metrics, result codes, result objects, validation, strict JSON and atomic writes). It
imports nothing else of ehsjax."""
