"""The traceable pieces under `sweep` and `tune`, for a batched or differentiated loop
of your own (the benchmarks time gradients with them).

- `resolve(plant, controller, names)`: gain and plant-parameter names to addresses
  (unknown names raise, naming the known ones);
- `configure(plant, controller, addresses, values)`: the plant and controller with
  those values set (traceable: works on tracers under `vmap` and `grad`);
- `rollout_terms(...)`: the cost terms `tune` combines, for one rollout at given
  values (traceable, differentiable).

```python
import jax
import ehsjax as ej
from ehsjax.lowlevel import configure, resolve

plant = ej.ehs_preset("paper")
ctrl = ej.make_controller("pid", plant)
where = resolve(plant, ctrl, ["Kp", "Kd"])
plants, ctrls = jax.vmap(lambda v: configure(plant, ctrl, where, v))(jax.numpy.ones((4, 2)))
```
"""

from ._batch._params import configure as configure
from ._batch._params import resolve as resolve
from ._batch._tune import rollout_terms as rollout_terms

__all__ = ["configure", "resolve", "rollout_terms"]
