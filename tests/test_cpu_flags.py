"""The XLA flags `import ehsjax` sets for the CPU backend (the emitters, each while loop as one
compiled function), and that a user's own win."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

import ehsjax

CHILD = "import os, ehsjax, jax.numpy as jnp; print(os.environ.get('XLA_FLAGS', '')); print(float(jnp.ones(3).sum()))"


def _child(code: str, xla_flags: str | None) -> list[str]:
    """The stdout lines of `code` run in a fresh process with `XLA_FLAGS` set to `xla_flags`
    (unset for None) and no `EHSJAX_HOST_DEVICES`."""
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "EHSJAX_HOST_DEVICES")}
    if xla_flags is not None:
        env["XLA_FLAGS"] = xla_flags
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip().splitlines()


def _flags_after_import(xla_flags: str | None) -> str:
    flags, total = _child(CHILD, xla_flags)[-2:]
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


LOOP_CHILD = ("import ehsjax, jax, jax.numpy as jnp\n"
              "f = lambda x: jax.lax.fori_loop(0, 100, lambda i, y: jnp.sin(y) + 0.5 * y, x)\n"
              "print('xla_cpu_small_call' in jax.jit(f).lower(jnp.ones(4096)).compile().as_text())")


def _loop_is_one_function(xla_flags: str | None) -> bool:
    return _child(LOOP_CHILD, xla_flags)[-1] == "True"


def test_a_fresh_import_compiles_a_large_loop_as_one_function():
    # a loop over 32 KiB of state: above XLA's default threshold, under the package's
    assert _loop_is_one_function(None)
    assert not _loop_is_one_function(f"--xla_backend_extra_options={ehsjax._SMALL_LOOP_KEY}=1024")


@pytest.mark.parametrize("given, expected", [
    ("", f"--xla_backend_extra_options={ehsjax._SMALL_LOOP_KEY}={ehsjax._SMALL_LOOP_BYTES}"),
    ("--a=1 --xla_backend_extra_options=k=v", f"--a=1 --xla_backend_extra_options=k=v,{ehsjax._SMALL_LOOP_KEY}="
     f"{ehsjax._SMALL_LOOP_BYTES}"),
    (f"--xla_backend_extra_options={ehsjax._SMALL_LOOP_KEY}=1024", f"--xla_backend_extra_options="
     f"{ehsjax._SMALL_LOOP_KEY}=1024"),
])
def test_the_loop_threshold_joins_the_users_extra_options_and_keeps_the_users_own(given, expected):
    assert ehsjax._with_small_loops(given) == expected
