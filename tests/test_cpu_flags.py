"""The XLA flags `import ehsjax` sets for the CPU backend, and that a user's own win."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

import ehsjax

CHILD = "import os, ehsjax, jax.numpy as jnp; print(os.environ.get('XLA_FLAGS', '')); print(float(jnp.ones(3).sum()))"


def _flags_after_import(xla_flags: str | None) -> str:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "EHSJAX_HOST_DEVICES")}
    if xla_flags is not None:
        env["XLA_FLAGS"] = xla_flags
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    flags, total = out.stdout.strip().splitlines()[-2:]
    assert float(total) == 3.0
    return flags


def _known() -> bool:
    low, high = ehsjax._LEGACY_EMITTERS_KNOWN
    return low <= ehsjax._jaxlib_version() < high


def test_a_fresh_import_sets_the_emitters_where_xla_knows_the_flag():
    flags = _flags_after_import(None)
    assert ("--xla_cpu_use_fusion_emitters=false" in flags) == _known(), flags


def test_the_users_own_emitters_flag_is_kept():
    flags = _flags_after_import("--xla_cpu_use_fusion_emitters=true")
    assert flags.count("xla_cpu_use_fusion_emitters") == 1 and "fusion_emitters=true" in flags, flags


@pytest.mark.parametrize("version, expected", [((0, 4, 30), False), ((0, 5, 3), True), ((0, 10, 2), True),
                                               ((0, 11, 0), False), ((), False)])
def test_the_flag_is_only_given_to_releases_that_know_it(monkeypatch, version, expected):
    monkeypatch.setattr(ehsjax, "_jaxlib_version", lambda: version)
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    ehsjax._cpu_flags()
    assert ("xla_cpu_use_fusion_emitters=false" in os.environ["XLA_FLAGS"]) == expected
    assert os.environ["XLA_FLAGS"].count("device_count") == 1
