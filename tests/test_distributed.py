"""A sweep split over two local CPU processes with jax.distributed equals the one-process sweep."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import jax
import numpy as np

import ehsjax as ej

PARAMS = {"Kp": np.linspace(300.0, 700.0, 5), "Ki": np.linspace(5e3, 2e4, 5)}
T1 = 0.3

_SCRIPT = r"""
import json, sys
import numpy as np
import ehsjax as ej
ej.init_distributed(sys.argv[1], 2, int(sys.argv[2]))
params = {"Kp": np.linspace(300.0, 700.0, 5), "Ki": np.linspace(5e3, 2e4, 5)}
plant = ej.ehs_preset("paper")
r = ej.sweep_distributed(plant, ej.make_controller("pid", plant), params, t1=0.3, chunk_size=2)
print("RESULT " + json.dumps({"metrics": {k: v.tolist() for k, v in r.metrics.items()},
                              "result": r.result.tolist(), "sizes": r.meta["configurations_per_process"]}))
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_process_share_covers_every_configuration_once():
    for n in (2, 5, 7, 64):
        for P in (1, 2, 3):
            if n < P:
                continue
            idx = np.concatenate([np.arange(n)[ej.process_share(n, i, P)] for i in range(P)])
            np.testing.assert_array_equal(idx, np.arange(n))


def test_two_processes_equal_one(tmp_path):
    script = tmp_path / "worker.py"
    script.write_text(_SCRIPT)
    addr = f"127.0.0.1:{_free_port()}"
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    procs = [subprocess.Popen([sys.executable, str(script), addr, str(i)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env) for i in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err[-3000:]
    docs = [json.loads(next(line for line in out.splitlines() if line.startswith("RESULT "))[7:]) for out, _ in outs]
    assert docs[0] == docs[1]  # every process holds the whole answer
    assert docs[0]["sizes"] == [3, 2]
    plant = ej.ehs_preset("paper")
    # the same layout as each worker: vmapped chunks of 2 on one device
    one = ej.sweep(plant, ej.make_controller("pid", plant), PARAMS, t1=T1, chunk_size=2, with_margins=False,
                   devices=jax.devices()[:1])
    assert docs[0]["result"] == one.result.tolist()
    for k, v in one.metrics.items():
        np.testing.assert_array_equal(np.asarray(docs[0]["metrics"][k]), v)
