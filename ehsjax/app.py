"""The application layer of ehsjax, as functions: what the `ehsjax` command prints and
writes, for scripts, notebooks and benchmarks that want the same output.

- text tables: `format_reproduce`, `format_evaluation`, `format_montecarlo`,
  `format_certificate`;
- the paper's Section 5 comparison written to a folder: `run_reproduce`;
- a tqdm `progress_bar` callback for `sweep` and `montecarlo`;
- `write_json` (and `json_text`, the same text without the file): strict JSON, the
  one way ehsjax writes it (non-finite numbers as null, with a note naming their
  keys), written atomically.

```python
import ehsjax as ej
from ehsjax.app import format_certificate

plant = ej.ehs_preset("paper")
print(format_certificate(ej.certify(ej.make_controller("proposed-revised", plant), plant)))
```
"""

from ._app._certificate_table import format_certificate as format_certificate
from ._app._progress import progress_bar as progress_bar
from ._app._reproduce import run_reproduce as run_reproduce
from ._app._tables import format_evaluation as format_evaluation
from ._app._tables import format_montecarlo as format_montecarlo
from ._app._tables import format_reproduce as format_reproduce
from ._core._json import json_text as json_text
from ._core._json import write_json as write_json

__all__ = [
    "format_certificate", "format_evaluation", "format_montecarlo", "format_reproduce", "json_text", "progress_bar",
    "run_reproduce", "write_json",
]
