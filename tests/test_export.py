"""The exported controller (ehsjax/_loop/_export.py and the generated C of
ehsjax/_loop/_cgen.py): the StableHLO artefact and the compiled C program give the JAX
step, and bad paths and other versions are refused."""

import numpy as np
import pytest
from helpers import DIGITAL_LIM as LIM
from helpers import DIGITAL_TS as TS
from helpers import PAPER_PLANT as PLANT
from helpers import run_step

import ehsjax as ej
from ehsjax._loop._discrete import discretize

MAIN_C = r"""#include <stdio.h>
#include "ehsjax_ctrl.h"
int main(void) {
    double c[EHSJAX_CTRL_NX], y[EHSJAX_CTRL_NY];
    ehsjax_ctrl_init(c);
    for (int64_t k = 0;; k++) {
        for (int i = 0; i < EHSJAX_CTRL_NY; i++)
            if (scanf("%lf", &y[i]) != 1) return 0;
        printf("%.17g\n", ehsjax_ctrl_step(c, y, k));
    }
}
"""


def test_exported_c_program_gives_the_jax_step(digital_run, tmp_path):
    import shutil
    import subprocess

    from ehsjax._loop._export import export_controller, load_controller

    c, s = digital_run
    d = discretize(c, PLANT, None, TS, method="zoh", delay=1, u_limit=LIM)
    out = tmp_path / "ctrl"
    man = export_controller(d, out)
    assert sorted(p.name for p in out.iterdir()) == ["ehsjax_ctrl.c", "ehsjax_ctrl.h", "manifest.json",
                                                      "step.stablehlo"]
    assert man["Ts_s"] == TS and man["design"]["delay_samples"] == 1 and man["outputs"][0]["unit"] == "V"
    ys = np.asarray(s.samples["y_meas"])  # the loop's recorded measurements
    u_jax, _ = run_step(d, ys)
    # the serialized StableHLO, loaded back
    art = load_controller(out)
    cf = art.init()
    u_hlo = []
    for k, y in enumerate(ys):
        u, cf = art.step(cf, y, k)
        u_hlo.append(float(u))
    np.testing.assert_allclose(u_hlo, u_jax, rtol=1e-12)
    assert "log(" in (out / "ehsjax_ctrl.c").read_text()  # the odd powers' vector_log, written as C's log
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc/gcc) on PATH: the generated C source is not compiled here")
    (out / "main.c").write_text(MAIN_C)
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Werror", "-o", str(tmp_path / "prog"), str(out / "main.c"),
                    str(out / "ehsjax_ctrl.c"), "-lm"], check=True, capture_output=True, text=True)
    run = subprocess.run([str(tmp_path / "prog")], input="\n".join(f"{v:.17g}" for v in ys), capture_output=True,
                         text=True, check=True)
    u_c = np.asarray([float(v) for v in run.stdout.split()])
    assert u_c.shape == u_jax.shape
    assert np.any(np.abs(u_jax) < LIM)  # not only the saturated values
    np.testing.assert_allclose(u_c, u_jax, rtol=1e-12, atol=0)


def test_export_refuses_bad_paths_and_other_versions(tmp_path):
    import json

    from ehsjax._loop._export import export_controller, load_controller

    d = discretize(ej.PID(), PLANT, None, 1e-3, method="zoh")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ValueError, match="not a folder"):
        export_controller(d, blocker)
    with pytest.raises(ValueError, match="does not exist"):
        export_controller(d, tmp_path / "missing" / "ctrl")
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("keep")
    with pytest.raises(ValueError, match="not an ehsjax export"):
        export_controller(d, other)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "other"]  # nothing half-written
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        import os

        if not os.access(ro, os.W_OK):  # (root can write anywhere)
            with pytest.raises(ValueError, match="not writable"):
                export_controller(d, ro / "ctrl")
    finally:
        ro.chmod(0o700)
    good = tmp_path / "good"
    export_controller(d, good)
    export_controller(d, good)  # an earlier export is replaced whole
    assert len(list(tmp_path.glob(".good.*"))) == 0
    m = json.loads((good / "manifest.json").read_text())
    m["ehsjax_version"] = "0.0.1-other"
    (good / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match="0.0.1-other"):
        load_controller(good)
