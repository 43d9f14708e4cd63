"""Numbers quoted in the README, the docs and the notebooks' text equal the values in
their kept output files. Nothing is recomputed: each row names the quoted text, the
file that backs it, the key in that file and how the value is written in the text."""

from __future__ import annotations

import json
import re
import statistics
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REP = "docs/reproduce_metrics_paper_t6.json"
REP_OLD = "docs/reproduce_metrics_paper_t6_before_stall_check.json"  # the same run before the stall check
TUNED = "docs/tuned_proposed_revised.json"
NB01 = "notebooks/01_reproduce_paper.ipynb"
INNER = "docs/inner_steps.json"
CLC = "docs/closed_loop_cost.json"
CLC_BL = "docs/closed_loop_cost_before_loops.json"  # the same table before each loop was one compiled function
CLC_REP = "docs/closed_loop_cost_repeat.json"  # a second run of the current code
CLC_BLOG = "docs/closed_loop_cost_before_log.json"  # the run before the odd powers' logarithm was vectorised
CLC_BLOG_REP = "docs/closed_loop_cost_before_log_repeat.json"  # and its second run
CLC_BS = "docs/closed_loop_cost_before_sine.json"  # the run before the reference's sine and the padded stages
CLC_BS_REP = "docs/closed_loop_cost_before_sine_repeat.json"  # and its second run
PEER = "compiled peer: numbalsoda LSODA, rtol 1e-8 on y / S (one configuration)"
CLC_PREV = "docs/closed_loop_cost_before_state_major.json"  # the same table with diffrax.Dopri8 as the default
CLC_MLIR = "docs/closed_loop_cost_before_emitters.json"  # the same table with XLA's default CPU emitters
CLC_NOM = "docs/closed_loop_cost_nominal_matched.json"  # the first with the LLVM IR emitters; matched rtol on the nominal
LAYOUT = "docs/stage_layout.json"
LAYOUT_T5 = "docs/stage_layout_tsit5.json"
CERT_T = "docs/certify_timing.json"
_CD, _CX = "runs.default.", "runs.diffrax_dopri8."
RHS = "docs/rhs_cost_ab.json"  # the A/B run of the four forms (an earlier version of rhs_cost.py)
RHS_NOW = "docs/rhs_cost.json"
GCK = "docs/gradient_checkpoints.json"
RCP = "docs/recompute.json"
MGR = "docs/metric_grid.json"
_RF = "recomputation.forms."
_RC = "cost.forms."

# (document, quoted text, kept file, key, formatting of the file's value -> the quoted number)
QUOTES = [
    # the stages' layout under vmap (docs/stage_layout.json)
    ("docs/benchmarks.md", "| 1 | 55.13 | 56.46 | 1.02 | 5.3e-09 |", LAYOUT, "rows.batch 1.dopri8.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 1 | 55.13 | 56.46 | 1.02 | 5.3e-09 |", LAYOUT, "rows.batch 1.diffrax-dopri8.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 1 | 55.13 | 56.46 | 1.02 | 5.3e-09 |", LAYOUT, "rows.batch 1.diffrax_over_state_major_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 1 | 55.13 | 56.46 | 1.02 | 5.3e-09 |", LAYOUT, "rows.batch 1.max_relative_metric_difference", lambda v: f"{v:.1e}"),
    ("docs/benchmarks.md", "| 8 | 32.14 | 33.76 | 1.05 | 2.6e-07 |", LAYOUT, "rows.batch 8.dopri8.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 8 | 32.14 | 33.76 | 1.05 | 2.6e-07 |", LAYOUT, "rows.batch 8.diffrax-dopri8.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 8 | 32.14 | 33.76 | 1.05 | 2.6e-07 |", LAYOUT, "rows.batch 8.diffrax_over_state_major_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 8 | 32.14 | 33.76 | 1.05 | 2.6e-07 |", LAYOUT, "rows.batch 8.max_relative_metric_difference", lambda v: f"{v:.1e}"),
    ("docs/benchmarks.md", "| 64 | 11.80 | 15.23 | 1.29 | 2.2e-06 |", LAYOUT, "rows.batch 64.dopri8.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 64 | 11.80 | 15.23 | 1.29 | 2.2e-06 |", LAYOUT, "rows.batch 64.diffrax-dopri8.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 64 | 11.80 | 15.23 | 1.29 | 2.2e-06 |", LAYOUT, "rows.batch 64.diffrax_over_state_major_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 64 | 11.80 | 15.23 | 1.29 | 2.2e-06 |", LAYOUT, "rows.batch 64.max_relative_metric_difference", lambda v: f"{v:.1e}"),
    ("docs/benchmarks.md", "| 256 | 11.16 | 15.33 | 1.37 | 4.0e-06 |", LAYOUT, "rows.batch 256.dopri8.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 256 | 11.16 | 15.33 | 1.37 | 4.0e-06 |", LAYOUT, "rows.batch 256.diffrax-dopri8.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 256 | 11.16 | 15.33 | 1.37 | 4.0e-06 |", LAYOUT, "rows.batch 256.diffrax_over_state_major_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 256 | 11.16 | 15.33 | 1.37 | 4.0e-06 |", LAYOUT, "rows.batch 256.max_relative_metric_difference", lambda v: f"{v:.1e}"),
    ("docs/benchmarks.md", "agree to 4e-6 (relative", LAYOUT, "rows.batch 256.max_relative_metric_difference", lambda v: f"{v:.0e}".replace("e-06", "e-6")),
    ("docs/benchmarks.md", "(medians 1 680 to 1 691)", LAYOUT, "rows.batch 1.diffrax-dopri8.steps_median",
     lambda v: f"{v:,.0f}".replace(",", " ")),
    ("docs/benchmarks.md", "(medians 1 680 to 1 691)", LAYOUT, "rows.batch 64.dopri8.steps_median",
     lambda v: f"{v:,.0f}".replace(",", " ")),
    # the certificate of `proposed` timed (docs/certify_timing.json)
    ("docs/benchmarks.md", "| `ehsjax.StateMajorDopri8` (the default) | 58.0 s | 104.1 s | 0.3 | 688 of 688", CERT_T,
     _CD + "wall_s", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "| `ehsjax.StateMajorDopri8` (the default) | 58.0 s | 104.1 s | 0.3 | 688 of 688", CERT_T,
     _CD + "cpu_s", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "| `ehsjax.StateMajorDopri8` (the default) | 58.0 s | 104.1 s | 0.3 | 688 of 688", CERT_T,
     _CD + "load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "| `ehsjax.StateMajorDopri8` (the default) | 58.0 s | 104.1 s | 0.3 | 688 of 688", CERT_T,
     _CD + "n_violations", lambda v: f"{v}"),
    ("docs/benchmarks.md", "| `diffrax.Dopri8` | 82.0 s | 149.5 s | 0.4 | 688 of 688", CERT_T, _CX + "wall_s",
     lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "| `diffrax.Dopri8` | 82.0 s | 149.5 s | 0.4 | 688 of 688", CERT_T, _CX + "cpu_s",
     lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "| `diffrax.Dopri8` | 82.0 s | 149.5 s | 0.4 | 688 of 688", CERT_T,
     _CX + "load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "certificate costs 1.44x the CPU time", CERT_T, "diffrax_over_default_cpu", lambda v: f"{v:.2f}"),
    ("docs/certificates.md", "58.0 s wall in a fresh process at load average 0.3", CERT_T, _CD + "wall_s",
     lambda v: f"{v:.1f}"),
    ("docs/certificates.md", "58.0 s wall in a fresh process at load average 0.3", CERT_T,
     _CD + "load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
    ("docs/certificates.md", "82.0 s with `--solver diffrax-dopri8`", CERT_T, _CX + "wall_s", lambda v: f"{v:.1f}"),
    *[(doc, text, "docs/certify_timing_before_loops.json", key, lambda v: f"{v:.1f}") for doc, text, key in [
        ("docs/certificates.md", "153.7 s and 242.2 s before each loop", _CD + "wall_s"),
        ("docs/certificates.md", "153.7 s and 242.2 s before each loop", _CX + "wall_s"),
        ("docs/benchmarks.md", "runs took 153.7 s and 242.2 s wall", _CD + "wall_s"),
        ("docs/benchmarks.md", "runs took 153.7 s and 242.2 s wall", _CX + "wall_s"),
        ("docs/benchmarks.md", "(280.4 s and 441.2 s CPU, 1.57x)", _CD + "cpu_s"),
        ("docs/benchmarks.md", "(280.4 s and 441.2 s CPU, 1.57x)", _CX + "cpu_s")]],
    ("docs/benchmarks.md", "(280.4 s and 441.2 s CPU, 1.57x)", "docs/certify_timing_before_loops.json",
     "diffrax_over_default_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "[The stages' layout under vmap](#the-stages-layout-under-vmap): 11.80 against\n  15.23 us", LAYOUT,
     "rows.batch 64.dopri8.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "[The stages' layout under vmap](#the-stages-layout-under-vmap): 11.80 against\n  15.23 us", LAYOUT,
     "rows.batch 64.diffrax-dopri8.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "`--method tsit5`, load 1.2): 7.58 against 8.25 us per configuration-step at 64\n  configurations (1.09x), 6.07 against 6.64 at 256 (1.09x), and one\n  configuration 36.71 against 35.90 (0.98x); metrics within 2.2e-5", LAYOUT_T5,
     "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "`--method tsit5`, load 1.2): 7.58 against 8.25 us per configuration-step at 64\n  configurations (1.09x), 6.07 against 6.64 at 256 (1.09x), and one\n  configuration 36.71 against 35.90 (0.98x); metrics within 2.2e-5", LAYOUT_T5,
     "rows.batch 64.tsit5.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "`--method tsit5`, load 1.2): 7.58 against 8.25 us per configuration-step at 64\n  configurations (1.09x), 6.07 against 6.64 at 256 (1.09x), and one\n  configuration 36.71 against 35.90 (0.98x); metrics within 2.2e-5", LAYOUT_T5,
     "rows.batch 64.diffrax-tsit5.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "`--method tsit5`, load 1.2): 7.58 against 8.25 us per configuration-step at 64\n  configurations (1.09x), 6.07 against 6.64 at 256 (1.09x), and one\n  configuration 36.71 against 35.90 (0.98x); metrics within 2.2e-5", LAYOUT_T5,
     "rows.batch 64.diffrax_over_state_major_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "`--method tsit5`, load 1.2): 7.58 against 8.25 us per configuration-step at 64\n  configurations (1.09x), 6.07 against 6.64 at 256 (1.09x), and one\n  configuration 36.71 against 35.90 (0.98x); metrics within 2.2e-5", LAYOUT_T5,
     "rows.batch 256.tsit5.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "`--method tsit5`, load 1.2): 7.58 against 8.25 us per configuration-step at 64\n  configurations (1.09x), 6.07 against 6.64 at 256 (1.09x), and one\n  configuration 36.71 against 35.90 (0.98x); metrics within 2.2e-5", LAYOUT_T5,
     "rows.batch 256.diffrax-tsit5.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "`--method tsit5`, load 1.2): 7.58 against 8.25 us per configuration-step at 64\n  configurations (1.09x), 6.07 against 6.64 at 256 (1.09x), and one\n  configuration 36.71 against 35.90 (0.98x); metrics within 2.2e-5", LAYOUT_T5,
     "rows.batch 256.diffrax_over_state_major_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "`--method tsit5`, load 1.2): 7.58 against 8.25 us per configuration-step at 64\n  configurations (1.09x), 6.07 against 6.64 at 256 (1.09x), and one\n  configuration 36.71 against 35.90 (0.98x); metrics within 2.2e-5", LAYOUT_T5,
     "rows.batch 1.tsit5.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "`--method tsit5`, load 1.2): 7.58 against 8.25 us per configuration-step at 64\n  configurations (1.09x), 6.07 against 6.64 at 256 (1.09x), and one\n  configuration 36.71 against 35.90 (0.98x); metrics within 2.2e-5", LAYOUT_T5,
     "rows.batch 1.diffrax-tsit5.us_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "`--method tsit5`, load 1.2): 7.58 against 8.25 us per configuration-step at 64\n  configurations (1.09x), 6.07 against 6.64 at 256 (1.09x), and one\n  configuration 36.71 against 35.90 (0.98x); metrics within 2.2e-5", LAYOUT_T5,
     "rows.batch 1.diffrax_over_state_major_per_config_step_cpu", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "`--method tsit5`, load 1.2): 7.58 against 8.25 us per configuration-step at 64\n  configurations (1.09x), 6.07 against 6.64 at 256 (1.09x), and one\n  configuration 36.71 against 35.90 (0.98x); metrics within 2.2e-5", LAYOUT_T5,
     "rows.batch 256.max_relative_metric_difference", lambda v: f"{v:.1e}".replace("e-05", "e-5")),
    # the one-run table (docs/closed_loop_cost.json) and the runs before it
    ("docs/benchmarks.md", '(load average 0.8 at its start). Its table:', CLC_BL,
     'machine.load_average_1_5_15_min_at_start.0', lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", 'costs 1.23x (1 s) and 1.27x (2 s) more per', CLC_BL,
     'table.0.ratios.sweep_with_diffrax_dopri8_over_default_per_config_cpu', lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", 'costs 1.23x (1 s) and 1.27x (2 s) more per', CLC_BL,
     'table.1.ratios.sweep_with_diffrax_dopri8_over_default_per_config_cpu', lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", 'costs 1.05x (1 s) and\n  0.94x (2 s)', CLC_BL,
     'table.0.ratios.simulate_with_diffrax_dopri8_over_default_cpu', lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", 'costs 1.05x (1 s) and\n  0.94x (2 s)', CLC_BL,
     'table.1.ratios.simulate_with_diffrax_dopri8_over_default_cpu', lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", 'ehsjax is 51x (1 s) and 45x (2 s)', CLC_BL,
     'table.0.ratios.scipy_over_batched_per_config_cpu', lambda v: f"{v:.0f}"),
    ("docs/benchmarks.md", 'ehsjax is 51x (1 s) and 45x (2 s)', CLC_BL,
     'table.1.ratios.scipy_over_batched_per_config_cpu', lambda v: f"{v:.0f}"),
    ("docs/benchmarks.md", 'costs\n  0.95x (1 s) and 0.93x (2 s)', CLC_BL,
     'table.0.ratios.compiled_over_batched_per_config_cpu', lambda v: f"{1 / v:.2f}"),
    ("docs/benchmarks.md", 'costs\n  0.95x (1 s) and 0.93x (2 s)', CLC_BL,
     'table.1.ratios.compiled_over_batched_per_config_cpu', lambda v: f"{1 / v:.2f}"),
    ("docs/benchmarks.md", '(ratios\n  1.058 and 1.077)', CLC_BL,
     'table.0.ratios.batched_throughput_per_machine_over_compiled_one_process_per_core', lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", '(ratios\n  1.058 and 1.077)', CLC_BL,
     'table.1.ratios.batched_throughput_per_machine_over_compiled_one_process_per_core', lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", '(load 0.4 at its start, the other 0.6)', CLC_MLIR,
     'machine.load_average_1_5_15_min_at_start.0', lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", '(load 0.4 at its start, the other 0.6)', CLC_NOM,
     'machine.load_average_1_5_15_min_at_start.0', lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", 'the sweep 0.0671 -> 0.0597 CPU s per', CLC_MLIR,
     'table.0.rows.ehsjax sweep (64 configurations, per configuration).cpu_s', lambda v: f"{v:.4f}"),
    ("docs/benchmarks.md", '0.148 -> 0.140 over 2 s', CLC_MLIR,
     'table.1.rows.ehsjax sweep (64 configurations, per configuration).cpu_s', lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", 'peer 0.721 -> 0.799 and 0.740 -> 0.788', CLC_MLIR,
     'table.0.ratios.batched_throughput_per_machine_over_compiled_one_process_per_core', lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", 'peer 0.721 -> 0.799 and 0.740 -> 0.788', CLC_MLIR,
     'table.1.ratios.batched_throughput_per_machine_over_compiled_one_process_per_core', lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", 'the sweep 0.0671 -> 0.0597 CPU s per', CLC_NOM,
     'table.0.rows.ehsjax sweep (64 configurations, per configuration).cpu_s', lambda v: f"{v:.4f}"),
    ("docs/benchmarks.md", '0.148 -> 0.140 over 2 s', CLC_NOM,
     'table.1.rows.ehsjax sweep (64 configurations, per configuration).cpu_s', lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", 'peer 0.721 -> 0.799 and 0.740 -> 0.788', CLC_NOM,
     'table.0.ratios.batched_throughput_per_machine_over_compiled_one_process_per_core', lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", 'peer 0.721 -> 0.799 and 0.740 -> 0.788', CLC_NOM,
     'table.1.ratios.batched_throughput_per_machine_over_compiled_one_process_per_core', lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", '(the compiled peer 0.0974 CPU s over\n  1 s in the run with `diffrax.Dopri8` as the default, 0.0341 here)', CLC_PREV,
     f"table.0.rows.{PEER}.cpu_s", lambda v: f"{v:.4f}"),
    ("docs/benchmarks.md", '(the compiled peer 0.0974 CPU s over\n  1 s in the run with `diffrax.Dopri8` as the default, 0.0341 here)', CLC_BL,
     f"table.0.rows.{PEER}.cpu_s", lambda v: f"{v:.4f}"),
    ("docs/benchmarks.md", '`ehsjax.tolerance_search` answered rtol\n  1e-7', CLC_BL,
     'table.0.rows.matched accuracy: ehsjax sweep, Dopri8 at the loosest rtol within 1e-08 m (64 configurations, per configuration).rtol', lambda v: f"{v:.0e}".replace("e-0", "e-")),
    ("docs/benchmarks.md", '(at 1e-6 the worst checked configuration was 2.5e-08 m off', CLC_BL,
     'table.0.rows.matched accuracy: ehsjax sweep, Dopri8 at the loosest rtol within 1e-08 m (64 configurations, per configuration).worst_error_of_the_checked_by_rtol_m.1e-06', lambda v: f"{v:.1e}"),
    ("docs/benchmarks.md", 'given within 1e-8 m); 4 810 steps per configuration over 1 s', CLC_BL,
     'table.0.rows.matched accuracy: ehsjax sweep, Dopri8 at the loosest rtol within 1e-08 m (64 configurations, per configuration).steps_per_config_median', lambda v: f"{v:,.0f}".replace(",", " ")),
    ("docs/benchmarks.md", 'instead\n  of 7 468 at the default', CLC_BL,
     'table.0.rows.ehsjax sweep (64 configurations, per configuration).steps_per_config_median', lambda v: f"{v:,.0f}".replace(",", " ")),
    ("docs/benchmarks.md", '(3.6e-9 m over 1 s, 5.8e-9 m over 2 s; its 1e-6 is 2.4e-7 m off)', CLC_BL,
     'table.0.rows.matched accuracy: compiled peer, numbalsoda LSODA at the loosest rtol within 1e-08 m (one configuration).errors_by_rtol_m.1e-07', lambda v: f"{v:.1e}".replace("e-0", "e-")),
    ("docs/benchmarks.md", '(3.6e-9 m over 1 s, 5.8e-9 m over 2 s; its 1e-6 is 2.4e-7 m off)', CLC_BL,
     'table.1.rows.matched accuracy: compiled peer, numbalsoda LSODA at the loosest rtol within 1e-08 m (one configuration).errors_by_rtol_m.1e-07', lambda v: f"{v:.1e}".replace("e-0", "e-")),
    ("docs/benchmarks.md", '(3.6e-9 m over 1 s, 5.8e-9 m over 2 s; its 1e-6 is 2.4e-7 m off)', CLC_BL,
     'table.0.rows.matched accuracy: compiled peer, numbalsoda LSODA at the loosest rtol within 1e-08 m (one configuration).errors_by_rtol_m.1e-06', lambda v: f"{v:.1e}".replace("e-0", "e-")),
    ("docs/benchmarks.md", "1.23x the compiled peer's over\n  1 s and 1.91x over 2 s", CLC_BL,
     'table.0.ratios.matched_accuracy_batched_throughput_per_machine_over_compiled_one_process_per_core', lambda v: f"{v:.3g}"),
    ("docs/benchmarks.md", "1.23x the compiled peer's over\n  1 s and 1.91x over 2 s", CLC_BL,
     'table.1.ratios.matched_accuracy_batched_throughput_per_machine_over_compiled_one_process_per_core', lambda v: f"{v:.3g}"),
    ("docs/benchmarks.md", 'LSODA at 1e-7 needs 147 415', CLC_BL,
     'table.1.rows.matched accuracy: compiled peer, numbalsoda LSODA at the loosest rtol within 1e-08 m (one configuration).nfev', lambda v: f"{v:,.0f}".replace(",", " ")),
    ("docs/benchmarks.md", 'evaluations over 2 s\n  against 43 061 over 1 s', CLC_BL,
     'table.0.rows.matched accuracy: compiled peer, numbalsoda LSODA at the loosest rtol within 1e-08 m (one configuration).nfev', lambda v: f"{v:,.0f}".replace(",", " ")),
    ("docs/benchmarks.md", 'found 1e-6 and reported 1.16x and 1.63x', CLC_NOM,
     'table.0.ratios.matched_accuracy_batched_throughput_per_machine_over_compiled_one_process_per_core', lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", 'found 1e-6 and reported 1.16x and 1.63x', CLC_NOM,
     'table.1.ratios.matched_accuracy_batched_throughput_per_machine_over_compiled_one_process_per_core', lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", 'One `simulate` costs 5.3x (1 s) and 5.5x (2 s)', CLC_BL,
     'table.0.ratios.single_over_compiled_cpu', lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", 'One `simulate` costs 5.3x (1 s) and 5.5x (2 s)', CLC_BL,
     'table.1.ratios.single_over_compiled_cpu', lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", 'costs 6.3-7.2x a forward run in this run', CLC_BL,
     'table.0.ratios.reverse_gradient_over_forward_cpu', lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", 'costs 6.3-7.2x a forward run in this run', CLC_BL,
     'table.1.ratios.reverse_gradient_over_forward_cpu', lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "3.7x (1 s) and 4.4x (2 s) the\n  compiled peer's finite differences", CLC_BL,
     'table.0.ratios.compiled_fd_gradient_over_ehsjax_reverse_gradient_cpu', lambda v: f"{1 / v:.1f}"),
    ("docs/benchmarks.md", "3.7x (1 s) and 4.4x (2 s) the\n  compiled peer's finite differences", CLC_BL,
     'table.1.ratios.compiled_fd_gradient_over_ehsjax_reverse_gradient_cpu', lambda v: f"{1 / v:.1f}"),
    ("docs/benchmarks.md", '(ratios 0.272 and 0.225)', CLC_BL,
     'table.0.ratios.compiled_fd_gradient_over_ehsjax_reverse_gradient_cpu', lambda v: f"{v:.3g}"),
    ("docs/benchmarks.md", '(ratios 0.272 and 0.225)', CLC_BL,
     'table.1.ratios.compiled_fd_gradient_over_ehsjax_reverse_gradient_cpu', lambda v: f"{v:.3g}"),
    ("docs/benchmarks.md", 'about as much or more (7.3x and 15.5x)', CLC_BL,
     'table.0.ratios.forward_mode_gradient_over_forward_cpu', lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", 'about as much or more (7.3x and 15.5x)', CLC_BL,
     'table.1.ratios.forward_mode_gradient_over_forward_cpu', lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "gradient costs 0.362 s per start on 1 s, 1.3x the peer's 0.269 s", CLC_BL,
     'table.0.rows.ehsjax gradient in 7 gains, reverse mode, 4 starts vmapped (per start).cpu_s', lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", "gradient costs 0.362 s per start on 1 s, 1.3x the peer's 0.269 s", CLC_BL,
     'table.0.rows.compiled peer: one-sided finite-difference gradient in 7 gains (8 LSODA solves).cpu_s', lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", "the odd power 25.2 ns per element", RHS_NOW, "ns_per_f64_element.odd power, pow", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "with `pow` against 16.3 ns as `exp(a log)`", RHS_NOW, "ns_per_f64_element.odd power, exp(a log)", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "the orifice's power 25.3 against", RHS_NOW, "ns_per_f64_element.orifice, pow", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "9.3 ns as `rsqrt(sqrt)`", RHS_NOW, "ns_per_f64_element.orifice, rsqrt(sqrt)", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "`delta^(1, 2, 3)` 26.2 against 1.3 ns", RHS_NOW, "ns_per_f64_element.delta^(1,2,3), pow", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "`delta^(1, 2, 3)` 26.2 against 1.3 ns", RHS_NOW, "ns_per_f64_element.delta^(1,2,3), products", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "24.2 ns per f64 element", RHS, "ns_per_f64_element.pow", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "against 15.5 ns for `exp(a log x)`", RHS, "ns_per_f64_element.exp(a log x)",
     lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "10.1 ns for `log`", RHS, "ns_per_f64_element.log", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "4.1 ns for `exp`", RHS, "ns_per_f64_element.exp", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "1.0 ns for a multiplication", RHS, "ns_per_f64_element.multiply", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "had 8 of them per", RHS, "rows.batch_64.pow.power_ops", lambda v: f"{v}"),
    ("docs/benchmarks.md", "compiler fuses the field into 31 kernels", RHS, "rows.batch_1.package.fused_kernels",
     lambda v: f"{v}"),
    ("docs/benchmarks.md", "state, into 18, at about 0.6x", RHS, "rows.batch_1.batch of one.fused_kernels",
     lambda v: f"{v}"),
    ("docs/benchmarks.md", "state, into 18, at about 0.6x", RHS, "rows.batch_1.over_pow.batch of one",
     lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "| general `pow` (before) | 32 | 1.28 | 0.500 |", RHS, "rows.batch_1.pow.fused_kernels", lambda v: f"{v}"),
    ("docs/benchmarks.md", "| general `pow` (before) | 32 | 1.28 | 0.500 |", RHS, "rows.batch_1.pow.cpu_us_per_config_eval",
     lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| general `pow` (before) | 32 | 1.28 | 0.500 |", RHS, "rows.batch_64.pow.cpu_us_per_config_eval",
     lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", "| the package | 31 | 1.50 | 0.386 |", RHS, "rows.batch_1.package.fused_kernels", lambda v: f"{v}"),
    ("docs/benchmarks.md", "| the package | 31 | 1.50 | 0.386 |", RHS, "rows.batch_1.package.cpu_us_per_config_eval",
     lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| the package | 31 | 1.50 | 0.386 |", RHS, "rows.batch_64.package.cpu_us_per_config_eval",
     lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", "| batch of one (not in the package) | 18 | 0.775 | 0.383 |", RHS, "rows.batch_1.batch of one.fused_kernels", lambda v: f"{v}"),
    ("docs/benchmarks.md", "| batch of one (not in the package) | 18 | 0.775 | 0.383 |", RHS, "rows.batch_1.batch of one.cpu_us_per_config_eval",
     lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", "| batch of one (not in the package) | 18 | 0.775 | 0.383 |", RHS, "rows.batch_64.batch of one.cpu_us_per_config_eval",
     lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", "| general `pow`, batch of one | 19 | 0.793 | 0.501 |", RHS, "rows.batch_1.pow, batch of one.fused_kernels", lambda v: f"{v}"),
    ("docs/benchmarks.md", "| general `pow`, batch of one | 19 | 0.793 | 0.501 |", RHS, "rows.batch_1.pow, batch of one.cpu_us_per_config_eval",
     lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", "| general `pow`, batch of one | 19 | 0.793 | 0.501 |", RHS, "rows.batch_64.pow, batch of one.cpu_us_per_config_eval",
     lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", "the package's powers take 0.772x the time", RHS, "rows.batch_64.over_pow.package",
     lambda v: f"{v:.3f}"),
    ("docs/benchmarks.md", "(1.17x here)", RHS, "rows.batch_1.over_pow.package", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "[`rhs_cost_ab.json`](rhs_cost_ab.json) (run at a load average\nof 0.9)", RHS,
     "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "| default | 2.97 | 4.11 | 0.7 MB |", GCK, "checkpoints.0.median_cpu_s", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| default | 2.97 | 4.11 | 0.7 MB |", GCK, "checkpoints.0.grad_over_forward_cpu",
     lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| default | 2.97 | 4.11 | 0.7 MB |", GCK, "checkpoints.0.temp_bytes", lambda v: f"{v / 1e6:.1f}"),
    ("docs/benchmarks.md", "| 8 000 | 4.05 | 5.53 | 4.5 MB |", GCK, "checkpoints.1.median_cpu_s", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 8 000 | 4.05 | 5.53 | 4.5 MB |", GCK, "checkpoints.1.grad_over_forward_cpu",
     lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 8 000 | 4.05 | 5.53 | 4.5 MB |", GCK, "checkpoints.1.temp_bytes", lambda v: f"{v / 1e6:.1f}"),
    ("docs/benchmarks.md", "| 16 000 | 2.43 | 3.75 | 9.0 MB |", GCK, "checkpoints.2.median_cpu_s", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 16 000 | 2.43 | 3.75 | 9.0 MB |", GCK, "checkpoints.2.grad_over_forward_cpu",
     lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "| 16 000 | 2.43 | 3.75 | 9.0 MB |", GCK, "checkpoints.2.temp_bytes", lambda v: f"{v / 1e6:.1f}"),
    ("docs/benchmarks.md", "(8 000: 2.62 to 4.33 s)", GCK, "checkpoints.1.cpu_s.2", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "(8 000: 2.62 to 4.33 s)", GCK, "checkpoints.1.cpu_s.1", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "the 7 gains, a load average of 1.4 at the start", GCK,
     "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "| `diffrax.Dopri8` + `PIDController` | 44.7 | 22.6 |", INNER,
     "one_configuration.diffrax Dopri8 + PIDController.cpu_us_per_config_step", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "| `diffrax.Dopri8` + `PIDController` | 44.7 | 22.6 |", INNER,
     "batch_64.diffrax Dopri8 + PIDController.cpu_us_per_config_step", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "| `BlockDopri8`, stages in a `fori_loop` | 64.8 | 23.4 |", INNER,
     "one_configuration.BlockDopri8, stages in a fori_loop.cpu_us_per_config_step", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "| `BlockDopri8`, stages in a `fori_loop` | 64.8 | 23.4 |", INNER,
     "batch_64.BlockDopri8, stages in a fori_loop.cpu_us_per_config_step", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "| `BlockDopri8`, stages written out | 202.8 | 17.8 |", INNER,
     "one_configuration.BlockDopri8, stages unrolled.cpu_us_per_config_step", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "| `BlockDopri8`, stages written out | 202.8 | 17.8 |", INNER,
     "batch_64.BlockDopri8, stages unrolled.cpu_us_per_config_step", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "compiles in 152 s instead of 28 s", INNER,
     "one_configuration.BlockDopri8, stages unrolled.first_call_s", lambda v: f"{v:.0f}"),
    ("docs/benchmarks.md", "compiles in 152 s instead of 28 s", INNER,
     "one_configuration.diffrax Dopri8 + PIDController.first_call_s", lambda v: f"{v:.0f}"),
    ("README.md", "tracks the reference to\n4.6e-7 m", REP, "controllers.proposed_revised.max_abs_error_steady",
     lambda v: f"{v:.1e}".replace("e-07", "e-7")),
    ("docs/results.md", "| 34 225 (to 0.003 s, stalled)", REP, "controllers.proposed.num_steps",
     lambda v: f"{v:,}".replace(",", " ")),
    ("docs/results.md", "| 34 225 (to 0.003 s, stalled)", REP, "controllers.proposed.stopped_at_s",
     lambda v: f"{v:.3f}"),
    ("docs/variants.md", "after 34 225 steps", REP, "controllers.proposed.num_steps",
     lambda v: f"{v:,}".replace(",", " ")),
    ("docs/model.md", "after 34 225 steps", REP, "controllers.proposed.num_steps", lambda v: f"{v:,}".replace(",", " ")),
    ("docs/model.md", "after 1.43\nmillion steps", REP_OLD, "controllers.proposed.num_steps",
     lambda v: f"{v / 1e6:.2f}"),
    ("docs/variants.md", "1.43 million solver steps", REP_OLD, "controllers.proposed.num_steps",
     lambda v: f"{v / 1e6:.2f}"),
    ("docs/results.md", "| 6 893 | 194 504 |", REP, "controllers.pid.num_steps", lambda v: f"{v:,}".replace(",", " ")),
    ("docs/results.md", "| 6 893 | 194 504 |", REP, "controllers.bsc.num_steps", lambda v: f"{v:,}".replace(",", " ")),
    ("docs/results.md", "| 4.4 s | 12.8 s | 8.7 s |", REP, "wall_time_s.proposed", lambda v: f"{v:.1f}"),
    ("docs/results.md", "| 4.4 s | 12.8 s | 8.7 s |", REP, "wall_time_s.pid", lambda v: f"{v:.1f}"),
    ("docs/sweeps-and-tuning.md", "| `pid` | 32/32 | median 1.01e-3 m, 95% 3.96e-3 m", "docs/montecarlo_pid.json",
     "table.max_abs_error_steady.2", lambda v: f"{v:.2e}".replace("e-03", "e-3")),
    ("docs/sweeps-and-tuning.md", "| `pid` | 32/32 | median 1.01e-3 m, 95% 3.96e-3 m", "docs/montecarlo_pid.json",
     "table.max_abs_error_steady.3", lambda v: f"{v:.2e}".replace("e-03", "e-3")),
    ("docs/sweeps-and-tuning.md", "| `pid` | 32/32 |", "docs/montecarlo_pid.json", "table.stable", str),
    ("docs/sweeps-and-tuning.md", "| `proposed-revised` | 32/32 | 4.58e-7 to 4.62e-7 m |",
     "docs/montecarlo_proposed_revised.json", "table.max_abs_error_steady.0",
     lambda v: f"{v:.2e}".replace("e-07", "e-7")),
    ("docs/sweeps-and-tuning.md", "| `proposed-revised` | 32/32 | 4.58e-7 to 4.62e-7 m |",
     "docs/montecarlo_proposed_revised.json", "table.max_abs_error_steady.4",
     lambda v: f"{v:.2e}".replace("e-07", "e-7")),
    ("docs/sweeps-and-tuning.md", "497 s of wall time", TUNED, "meta.wall_time_s", lambda v: f"{v:.0f}"),
    ("docs/sweeps-and-tuning.md", "`kappa = (1828, 952, 476)`", TUNED, "gains.kappa1", lambda v: f"{v:.0f}"),
    ("docs/sweeps-and-tuning.md", "`kappa = (1828, 952, 476)`", TUNED, "gains.kappa3", lambda v: f"{v:.0f}"),
    ("docs/sweeps-and-tuning.md", "`omega = (7.45, 106.5)`", TUNED, "gains.omega2", lambda v: f"{v:.2f}"),
    ("docs/model.md", "0.0356 m (RMS 0.0252 m over [2, 4] s)", NB01,
     r"output:paper-as-printed, bounds off +max\|e\| \[2, 4\] s = ([0-9.]+) m", lambda v: v),
    ("docs/results.md", "0.0356 m (RMS 0.0252 m over [2, 4] s)", NB01,
     r"output:paper-as-printed, bounds off .*rms = ([0-9.]+) m", lambda v: v),
    ("docs/results.md", "0.0356 m (RMS 0.0252 m over [2, 4] s) with `|u|` up to 387 V", NB01,
     r"output:paper-as-printed, bounds off .*max\|u\| = ([0-9.]+) V", lambda v: v),
]
QUOTES += [
    (doc, text, kept, key, fmt) for doc, text, kept, key, fmt in [
        ("README.md", "QUICKSTART_S", "docs/quickstart_timing.json", "first_simulate_s", lambda v: f"{v:.0f}"),
        ("README.md", "QUICKSTART_S", "docs/quickstart_timing.json", "second_simulate_new_gains_s",
         lambda v: f"{v:.1f}"),
        ("docs/index.md", "QUICKSTART_S", "docs/quickstart_timing.json", "first_simulate_s", lambda v: f"{v:.0f}"),
        ("README.md", "REPRODUCE_S", "docs/reproduce_timing.json", "wall_time_s", lambda v: f"{v:.0f}"),
        ("docs/benchmarks.md", "(5.3 s for the first call, 1.42 s", "docs/closed_loop_cost_full_run.json",
         "fresh_process.first_call_s", lambda v: f"{v:.1f}"),
        ("docs/benchmarks.md", "(5.3 s for the first call, 1.42 s", "docs/closed_loop_cost_full_run.json",
         "fresh_process.warm_wall_s", lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", "| `import ehsjax` | 1.72 s |", "docs/quickstart_timing.json", "runs.1.import_s",
         lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", "| first call (tracing, compilation and one run) | 4.79 s |", "docs/quickstart_timing.json",
         "runs.1.first_simulate_s",
         lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", "| second call, new gain values (no recompilation) | 0.34 s |", "docs/quickstart_timing.json",
         "runs.1.second_simulate_new_gains_s",
         lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", "(3.09 s for the first call, 0.89 s for the second", "docs/quickstart_timing_before_loops.json",
         "runs.0.first_simulate_s", lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", "(3.09 s for the first call, 0.89 s for the second", "docs/quickstart_timing_before_loops.json",
         "runs.0.second_simulate_new_gains_s", lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", "machine: its `import ehsjax` took 1.02 s)", "docs/quickstart_timing_before_loops.json",
         "runs.0.import_s", lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", "wall seconds; load average 1.1 at the start):", "docs/quickstart_timing.json",
         "load_average_1_5_15.0", lambda v: f"{v:.1f}"),
        ("docs/benchmarks.md", "over t1 = 4 s\n(41 678 steps", "docs/quickstart_timing.json", "runs.1.num_steps",
         lambda v: f"{v:,}".replace(",", " ")),
        ("docs/benchmarks.md", "(6.60 against 6.71 forward runs)", "docs/continuous_adjoint.json",
         "rows.continuous adjoint, backward Tsit5 at rtol 1e-04.over_forward_cpu", lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", "(6.60 against 6.71 forward runs)", "docs/continuous_adjoint.json",
         "rows.reverse mode through the solver.over_forward_cpu", lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", "| reverse mode through the solver (the package's way) | 1.67 (1.39) | 6.71 | | 1.4e-06 |",
         "docs/continuous_adjoint.json", 'rows.reverse mode through the solver.cpu_s', lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", "| reverse mode through the solver (the package's way) | 1.67 (1.39) | 6.71 | | 1.4e-06 |",
         "docs/continuous_adjoint.json", 'rows.reverse mode through the solver.wall_s', lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", "| reverse mode through the solver (the package's way) | 1.67 (1.39) | 6.71 | | 1.4e-06 |",
         "docs/continuous_adjoint.json", 'rows.reverse mode through the solver.over_forward_cpu', lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", "| reverse mode through the solver (the package's way) | 1.67 (1.39) | 6.71 | | 1.4e-06 |",
         "docs/continuous_adjoint.json", 'rows.reverse mode through the solver.max_rel_diff_vs_central_differences', lambda v: f"{v:.1e}"),
        ("docs/benchmarks.md", '| continuous adjoint, backward Tsit5 at rtol 1e-4 | 1.64 (0.83) | 6.60 | 8 833 | 1.8e-06 |',
         "docs/continuous_adjoint.json", 'rows.continuous adjoint, backward Tsit5 at rtol 1e-04.cpu_s', lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", '| continuous adjoint, backward Tsit5 at rtol 1e-4 | 1.64 (0.83) | 6.60 | 8 833 | 1.8e-06 |',
         "docs/continuous_adjoint.json", 'rows.continuous adjoint, backward Tsit5 at rtol 1e-04.wall_s', lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", '| continuous adjoint, backward Tsit5 at rtol 1e-4 | 1.64 (0.83) | 6.60 | 8 833 | 1.8e-06 |',
         "docs/continuous_adjoint.json", 'rows.continuous adjoint, backward Tsit5 at rtol 1e-04.over_forward_cpu', lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", '| continuous adjoint, backward Tsit5 at rtol 1e-4 | 1.64 (0.83) | 6.60 | 8 833 | 1.8e-06 |',
         "docs/continuous_adjoint.json", 'rows.continuous adjoint, backward Tsit5 at rtol 1e-04.backward_steps', lambda v: f"{v:,}".replace(",", " ")),
        ("docs/benchmarks.md", '| continuous adjoint, backward Tsit5 at rtol 1e-4 | 1.64 (0.83) | 6.60 | 8 833 | 1.8e-06 |',
         "docs/continuous_adjoint.json", 'rows.continuous adjoint, backward Tsit5 at rtol 1e-04.max_rel_diff_vs_central_differences', lambda v: f"{v:.1e}"),
        ("docs/benchmarks.md", '| continuous adjoint, backward Tsit5 at rtol 1e-6 | 2.61 (1.32) | 10.5 | 16 429 | 1.5e-06 |',
         "docs/continuous_adjoint.json", 'rows.continuous adjoint, backward Tsit5 at rtol 1e-06.cpu_s', lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", '| continuous adjoint, backward Tsit5 at rtol 1e-6 | 2.61 (1.32) | 10.5 | 16 429 | 1.5e-06 |',
         "docs/continuous_adjoint.json", 'rows.continuous adjoint, backward Tsit5 at rtol 1e-06.wall_s', lambda v: f"{v:.2f}"),
        ("docs/benchmarks.md", '| continuous adjoint, backward Tsit5 at rtol 1e-6 | 2.61 (1.32) | 10.5 | 16 429 | 1.5e-06 |',
         "docs/continuous_adjoint.json", 'rows.continuous adjoint, backward Tsit5 at rtol 1e-06.over_forward_cpu', lambda v: f"{v:.1f}"),
        ("docs/benchmarks.md", '| continuous adjoint, backward Tsit5 at rtol 1e-6 | 2.61 (1.32) | 10.5 | 16 429 | 1.5e-06 |',
         "docs/continuous_adjoint.json", 'rows.continuous adjoint, backward Tsit5 at rtol 1e-06.backward_steps', lambda v: f"{v:,}".replace(",", " ")),
        ("docs/benchmarks.md", '| continuous adjoint, backward Tsit5 at rtol 1e-6 | 2.61 (1.32) | 10.5 | 16 429 | 1.5e-06 |',
         "docs/continuous_adjoint.json", 'rows.continuous adjoint, backward Tsit5 at rtol 1e-06.max_rel_diff_vs_central_differences', lambda v: f"{v:.1e}"),
        ("docs/benchmarks.md", "The Jacobian's fastest mode at `t = 0` is at -27 589 1/s",
         "docs/continuous_adjoint.json", 'backward_step_cap.fastest_rate_of_the_jacobian_at_t0_per_s', lambda v: f"{v:,.0f}".replace(",", " ")),
        ("docs/benchmarks.md", 'caps an explicit step at 1.14e-4 s',
         "docs/continuous_adjoint.json", 'backward_step_cap.cap_s', lambda v: f"{v:.2e}".replace("e-04", "e-4")),
        ("docs/benchmarks.md", 'at least 8 758 steps over 1 s',
         "docs/continuous_adjoint.json", 'backward_step_cap.fewest_backward_steps_the_cap_allows', lambda v: f"{v:,.0f}".replace(",", " ")),
        ("docs/benchmarks.md", "| one run per core (the default; 2 at a time here) | 17.4 | 25.9 |",
         "docs/reproduce_timing.json", "settings.one run per core (default).median_wall_s", lambda v: f"{v:.1f}"),
        ("docs/benchmarks.md", "| one run per core (the default; 2 at a time here) | 17.4 | 25.9 |",
         "docs/reproduce_timing.json", "settings.one run per core (default).median_cpu_s", lambda v: f"{v:.1f}"),
        ("docs/benchmarks.md", "| one run at a time (`--runs-at-once 1`) | 18.6 | 24.8 |",
         "docs/reproduce_timing.json", "settings.one run at a time (--runs-at-once 1).median_wall_s",
         lambda v: f"{v:.1f}"),
        ("docs/benchmarks.md", "| one run at a time (`--runs-at-once 1`) | 18.6 | 24.8 |",
         "docs/reproduce_timing.json", "settings.one run at a time (--runs-at-once 1).median_cpu_s",
         lambda v: f"{v:.1f}"),
        ("docs/benchmarks.md", "(load average 0.8 at\nthe start). Each run is the README's", "docs/reproduce_timing.json",
         "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
        *[("docs/benchmarks.md", text, "docs/reproduce_timing_before_loops.json", key, lambda v: f"{v:.1f}")
          for text, key in [("40.9 s and 53.5 s (69.7 s and 70.1 s CPU)", "settings.one run per core (default).median_wall_s"),
                            ("40.9 s and 53.5 s (69.7 s and 70.1 s CPU)", "settings.one run at a time (--runs-at-once 1).median_wall_s"),
                            ("40.9 s and 53.5 s (69.7 s and 70.1 s CPU)", "settings.one run per core (default).median_cpu_s"),
                            ("40.9 s and 53.5 s (69.7 s and 70.1 s CPU)", "settings.one run at a time (--runs-at-once 1).median_cpu_s")]],
        ("docs/benchmarks.md", "One at a time takes 1.07x the wall time", "docs/reproduce_timing.json",
         "one_at_a_time_over_default_wall", lambda v: f"{v:.2f}"),
        ("docs/certificates.md", "**0 of 688**", "docs/scenario_proposed_revised.json", "n_samples",
         lambda v: f"{v}"),
        ("docs/certificates.md", "**0 of 688**", "docs/scenario_proposed_revised.json", "n_violations",
         lambda v: f"{v}"),
        ("docs/certificates.md", "smallest margin 0.491", "docs/scenario_proposed_revised.json",
         "worst.smallest_margin", lambda v: f"{v:.3f}"),
        ("docs/certificates.md", "(`max|e| = 4.78e-7 m`, sample 300", "docs/scenario_proposed_revised.json",
         "worst.metrics.max_abs_error_steady", lambda v: f"{v:.2e}".replace("e-07", "e-7")),
        ("docs/certificates.md", "571 s on a shared 2-core CPU", "docs/scenario_proposed_revised.json",
         "how.wall_time_s", lambda v: f"{v:.0f}"),
        ("docs/certificates.md", "a median of 18,705 steps", "docs/scenario_proposed_revised.json",
         "how.num_steps_per_config.median", lambda v: f"{v:,.0f}"),
    ] if (ROOT / kept).exists()
]


# docs/benchmarks.md and docs/own-plant.md against docs/recompute.json and docs/metric_grid.json
def _e(v):
    return f"{v:.1e}" if v < 1e-3 else f"{v:.3f}"


_RCP_ROWS = [("as is", "| as it is (the package) | 1 837 | 7.0e-05 | 7.0e-05 | 7.0e-05 |"),
             ("batch of one", "| batch of one | 1 822 | 0.110 | 0.821 | 3.7e-04 |"),
             ("batch of one + barriers", "| batch of one, barriers | 1 822 | 0.110 | 0.821 | 3.7e-04 |"),
             ("batch of one, JVP as is", "| batch of one, JVP as it is | 1 822 | 0.110 | 0.821 | 3.7e-04 |"),
             ("batch of one, tanh through exp", "| batch of one, tanh through exp | 1 846 | 1.4e-04 | 1.4e-04 | 1.4e-04 |"),
             ("as is, tanh through exp", "| as it is, tanh through exp | 1 837 | 1.4e-04 | 1.4e-04 | 1.4e-04 |")]
QUOTES += [
    ("docs/benchmarks.md", "[`recompute.json`](recompute.json) (load average 0.1 at", RCP,
     "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
] + [
    ("docs/benchmarks.md", row, RCP, f"{_RF}{form}.gradients.{k}.max_rel_error_vs_fd", _e)
    for form, row in _RCP_ROWS for k in ("default", "20", "4096")
] + [
    ("docs/benchmarks.md", row, RCP, f"{_RF}{form}.steps", lambda v: f"{v:,}".replace(",", " "))
    for form, row in _RCP_ROWS
] + [
    ("docs/benchmarks.md", "(d/dKd is -0.0831 with the default checkpoints", RCP,
     _RF + "batch of one.gradients.default.gradient.2", lambda v: f"{v:.4f}"),
    ("docs/benchmarks.md", "-0.0134 with 20, against\n-0.0749 from central", RCP,
     _RF + "batch of one.gradients.20.gradient.2", lambda v: f"{v:.4f}"),
    ("docs/benchmarks.md", "-0.0134 with 20, against\n-0.0749 from central", RCP,
     _RF + "batch of one.central_differences.2", lambda v: f"{v:.4f}"),
] + [
    ("docs/benchmarks.md", quoted, RCP, _RC + key, fmt) for quoted, key, fmt in [
        ("one forward run 0.247 s as it is", "as is.forward_cpu_s", lambda v: f"{v:.3f}"),
        ("and 0.190 s as a batch of one", "batch of one.forward_cpu_s", lambda v: f"{v:.3f}"),
        ("reverse gradient 1.81 against 1.51 s", "as is.gradient_cpu_s", lambda v: f"{v:.2f}"),
        ("reverse gradient 1.81 against 1.51 s", "batch of one.gradient_cpu_s", lambda v: f"{v:.2f}"),
        ("a batch of 16 0.0803\nagainst 0.0820 s", "as is.batched_per_config_cpu_s", lambda v: f"{v:.4f}"),
        ("a batch of 16 0.0803\nagainst 0.0820 s", "batch of one.batched_per_config_cpu_s", lambda v: f"{v:.4f}"),
        ("through `exp`, 0.194 s, 1.57 s and 0.0811 s", "batch of one, tanh through exp.forward_cpu_s",
         lambda v: f"{v:.3f}"),
        ("through `exp`, 0.194 s, 1.57 s and 0.0811 s", "batch of one, tanh through exp.gradient_cpu_s",
         lambda v: f"{v:.2f}"),
        ("through `exp`, 0.194 s, 1.57 s and 0.0811 s", "batch of one, tanh through exp.batched_per_config_cpu_s",
         lambda v: f"{v:.4f}"),
    ]
]

QUOTES += [
    ("docs/own-plant.md", "gave\ngradients 11 % off with the default checkpoints and 82 % off with 20", RCP,
     _RF + "batch of one.gradients.default.max_rel_error_vs_fd", lambda v: f"{100 * v:.0f}"),
    ("docs/own-plant.md", "gave\ngradients 11 % off with the default checkpoints and 82 % off with 20", RCP,
     _RF + "batch of one.gradients.20.max_rel_error_vs_fd", lambda v: f"{100 * v:.0f}"),
]


def _mg(h, dt, key):
    return f"horizons.{h}.rows.{dt}.{key}"


QUOTES += [
    ("docs/benchmarks.md", "[`metric_grid.json`](metric_grid.json) (load average 0.6", MGR,
     "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
] + [
    ("docs/benchmarks.md", row, MGR, _mg(h, dt, "cpu_s_per_config"), fmt)
    for dt, row in [("1e-04", "| 1e-4 s (the default) | 0.0843 | 0.211 |"), ("2e-04", "| 2e-4 s | 0.0824 | 0.207 |"),
                    ("5e-04", "| 5e-4 s | 0.0820 | 0.204 |"), ("1e-03", "| 1e-3 s | 0.0817 | 0.205 |")]
    for h, fmt in [(0, lambda v: f"{v:.4f}"), (1, lambda v: f"{v:.3f}")]
] + [
    ("docs/benchmarks.md", "saves 3.1 % (1 s) and 2.8 % (2 s)", MGR, _mg(0, "1e-03", "over_finest_cpu"),
     lambda v: f"{100 * (1 - v):.1f}"),
    ("docs/benchmarks.md", "saves 3.1 % (1 s) and 2.8 % (2 s)", MGR, _mg(1, "1e-03", "over_finest_cpu"),
     lambda v: f"{100 * (1 - v):.1f}"),
    ("docs/benchmarks.md", "(7 466 per configuration over 1 s, median)", MGR, _mg(0, "1e-03", "median_steps"),
     lambda v: f"{v:,.0f}".replace(",", " ")),
    ("docs/benchmarks.md", "by at\nmost 4.9e-04 (relative)", MGR,
     _mg(0, "1e-03", "max_rel_difference_vs_finest.rms_error_steady"), lambda v: f"{v:.1e}"),
    ("docs/benchmarks.md", "steady maximum error by\n8.8e-06 over 1 s (1.8e-03 over 2 s)", MGR,
     _mg(0, "1e-03", "max_rel_difference_vs_finest.max_abs_error_steady"), lambda v: f"{v:.1e}"),
    ("docs/benchmarks.md", "steady maximum error by\n8.8e-06 over 1 s (1.8e-03 over 2 s)", MGR,
     _mg(1, "1e-03", "max_rel_difference_vs_finest.max_abs_error_steady"), lambda v: f"{v:.1e}"),
]

# docs/example-plants.md: every number of its table and its text against docs/example_plants.json
EXP = "docs/example_plants.json"
_G3 = lambda v: f"{v:.3g}"  # noqa: E731
_F0 = lambda v: f"{v:.0f}"  # noqa: E731
EXP_ROWS = {  # (plant, controller) -> the row as the page prints it
    ("flexible-joint", "rule-proposed"): ("| flexible-joint (rad, N m) | `rule-proposed` | 0 (success)"
        " | 0.0208 | 0.0123 | 501 | 501 | 7819 |"),
    ("flexible-joint", "rule-bsc"): "| flexible-joint (rad, N m) | `rule-bsc` | 1 (diverged) | — | — | — | — | 129 |",
    ("flexible-joint", "rule-adrc"): ("| flexible-joint (rad, N m) | `rule-adrc` | 0 (success)"
        " | 0.00269 | 0.0018 | 3.13 | 0.21 | 234 |"),
    ("dc-motor-arm", "rule-proposed"): ("| dc-motor-arm (rad, V) | `rule-proposed` | 0 (success)"
        " | 6.76e-05 | 4.33e-05 | 360 | 11.5 | 1211 |"),
    ("dc-motor-arm", "rule-pid"): ("| dc-motor-arm (rad, V) | `rule-pid` | 0 (success)"
        " | 0.063 | 0.0356 | 11.5 | 11.5 | 137 |"),
    ("dc-motor-arm", "rule-bsc"): ("| dc-motor-arm (rad, V) | `rule-bsc` | 0 (success)"
        " | 3.16e-05 | 2.47e-05 | 360 | 11.5 | 1734 |"),
    ("dc-motor-arm", "rule-adrc"): ("| dc-motor-arm (rad, V) | `rule-adrc` | 0 (success)"
        " | 0.00402 | 0.00216 | 18.9 | 11.5 | 266 |"),
    ("friction-mass", "rule-proposed"): ("| friction-mass (m, N) | `rule-proposed` | 0 (success)"
        " | 0.000254 | 4.5e-05 | 61.8 | 1.44 | 2561 |"),
    ("friction-mass", "rule-pid"): ("| friction-mass (m, N) | `rule-pid` | 0 (success)"
        " | 2.45e-05 | 1.11e-05 | 52.3 | 3.24 | 3072 |"),
    ("friction-mass", "rule-bsc"): ("| friction-mass (m, N) | `rule-bsc` | 0 (success)"
        " | 3.07e-05 | 2.17e-05 | 62.8 | 1.08 | 2549 |"),
    ("friction-mass", "rule-adrc"): ("| friction-mass (m, N) | `rule-adrc` | 0 (success)"
        " | 0.00171 | 0.00041 | 6.28 | 1.64 | 2562 |"),
    ("ehs", "rule-proposed"): ("| ehs (m, V) | `rule-proposed` | 0 (success)"
        " | 1.52e-06 | 1.06e-06 | 309 | 1.72 | 9200 |"),
    ("ehs", "rule-pid"): "| ehs (m, V) | `rule-pid` | 0 (success) | 0.000894 | 0.000636 | 99.8 | 1.73 | 734 |",
    ("ehs", "rule-bsc"): "| ehs (m, V) | `rule-bsc` | 0 (success) | 5.08e-07 | 3.56e-07 | 2.38e+03 | 1.72 | 11423 |",
    ("ehs", "rule-adrc"): "| ehs (m, V) | `rule-adrc` | 0 (success) | 6.9e-05 | 4.8e-05 | 112 | 1.72 | 1800 |",
    ("ehs", "proposed-revised"): ("| ehs (m, V) | `proposed-revised` | 0 (success)"
        " | 4.6e-07 | 3.22e-07 | 102 | 1.72 | 10392 |"),
    ("ehs", "pid"): "| ehs (m, V) | `pid` | 0 (success) | 0.00053 | 0.000377 | 127 | 1.73 | 1373 |",
}
_EXP_COLS = [("result", str), ("steps_per_simulated_s", _F0)] + [
    (k, lambda v: "—" if v is None else f"{v:.3g}")
    for k in ("max_abs_error_steady", "rms_error_steady", "max_abs_u", "max_abs_u_steady")]


def _k(p, c, key):
    return f"plants.{p}.controllers.{c}.{key}"


QUOTES += [("docs/example-plants.md", row, EXP, _k(p, c, k), f)
           for (p, c), row in EXP_ROWS.items() for k, f in _EXP_COLS]
QUOTES += [("docs/example-plants.md", text, EXP, key, fmt) for text, key, fmt in [
    ("| flexible-joint (rad, N m) | `rule-pid` | refused by the rule |", _k("flexible-joint", "rule-pid", "refused"),
     lambda v: "refused" if v else "run"),
    ('rule\'s words: "no PID crossover at or below\n50 rad/s', _k("flexible-joint", "rule-pid", "message"),
     lambda v: v.split()[5]),
    ("| `flexible-joint` | 50 | 200 | 6 | 2 to 6 |", "plants.flexible-joint.bandwidth_rad_s", _F0),
    ("| `flexible-joint` | 50 | 200 | 6 | 2 to 6 |", "plants.flexible-joint.observer_bandwidth_rad_s", _F0),
    ("| `flexible-joint` | 50 | 200 | 6 | 2 to 6 |", "plants.flexible-joint.t1_s", _F0),
    ("| `dc-motor-arm` | 50 | 200 | 15 | 2 to 15 |", "plants.dc-motor-arm.bandwidth_rad_s", _F0),
    ("| `dc-motor-arm` | 50 | 200 | 15 | 2 to 15 |", "plants.dc-motor-arm.observer_bandwidth_rad_s", _F0),
    ("| `dc-motor-arm` | 50 | 200 | 15 | 2 to 15 |", "plants.dc-motor-arm.t1_s", _F0),
    ("| `friction-mass` | 20 | 80 | 10 | 2 to 10 |", "plants.friction-mass.bandwidth_rad_s", _F0),
    ("| `friction-mass` | 20 | 80 | 10 | 2 to 10 |", "plants.friction-mass.observer_bandwidth_rad_s", _F0),
    ("| `friction-mass` | 20 | 80 | 10 | 2 to 10 |", "plants.friction-mass.t1_s", _F0),
    ("| `ehs` | 500 | 2000 | 4 | 2 to 4 |", "plants.ehs.bandwidth_rad_s", _F0),
    ("| `ehs` | 500 | 2000 | 4 | 2 to 4 |", "plants.ehs.observer_bandwidth_rad_s", _F0),
    ("| `ehs` | 500 | 2000 | 4 | 2 to 4 |", "plants.ehs.t1_s", _F0),
    ("| `ehs` | 500 | 2000 | 4 | 2 to 4 |", "plants.ehs.steady_window_s", lambda v: f"{v[0]:.0f}"),
    ("the input ranges are `+-2 N m` (flexible joint)", "plants.flexible-joint.input_range", lambda v: f"{v[1]:.0f}"),
    ("`+-24 V` (DC-motor arm)", "plants.dc-motor-arm.input_range", lambda v: f"{v[1]:.0f}"),
    ("`+-10 N`", "plants.friction-mass.input_range", lambda v: f"{v[1]:.0f}"),
    ("`+-10 V` (EHS)", "plants.ehs.input_range", lambda v: f"{v[1]:.0f}"),
    ("(about 12 minutes on a shared 2-core CPU", "total_wall_s", lambda v: f"{v / 60:.0f}"),
    ("tracks to 1.52e-06 m", _k("ehs", "rule-proposed", "max_abs_error_steady"), _G3),
    ("`proposed-revised` (4.6e-07 m)", _k("ehs", "proposed-revised", "max_abs_error_steady"), _G3),
    ("the same steady input (1.72 V)", _k("ehs", "proposed-revised", "max_abs_u_steady"), _G3),
    ("the same steady input (1.72 V)", _k("ehs", "rule-proposed", "max_abs_u_steady"), _G3),
    ("PID (0.000894 m)", _k("ehs", "rule-pid", "max_abs_error_steady"), _G3),
    ("the paper's PID (0.00053 m)", _k("ehs", "pid", "max_abs_error_steady"), _G3),
    ("within 6.76e-05 rad and 3.16e-05 rad", _k("dc-motor-arm", "rule-proposed", "max_abs_error_steady"), _G3),
    ("within 6.76e-05 rad and 3.16e-05 rad", _k("dc-motor-arm", "rule-bsc", "max_abs_error_steady"), _G3),
    ("ADRC (0.00402 rad)", _k("dc-motor-arm", "rule-adrc", "max_abs_error_steady"), _G3),
    ("the PID (0.063 rad)", _k("dc-motor-arm", "rule-pid", "max_abs_error_steady"), _G3),
    ("the same 11.5 V in steady state", _k("dc-motor-arm", "rule-pid", "max_abs_u_steady"), _G3),
    ("the same 11.5 V in steady state", _k("dc-motor-arm", "rule-proposed", "max_abs_u_steady"), _G3),
    ("360 V on the DC-motor arm", _k("dc-motor-arm", "rule-proposed", "max_abs_u"), _G3),
    ("309 V on the EHS", _k("ehs", "rule-proposed", "max_abs_u"), _G3),
    ("2.38e+03 V", _k("ehs", "rule-bsc", "max_abs_u"), _G3),
    ("holds the link to 0.0208 rad", _k("flexible-joint", "rule-proposed", "max_abs_error_steady"), _G3),
    ("an input of 501 N m", _k("flexible-joint", "rule-proposed", "max_abs_u_steady"), _G3),
    ("(0.00269 rad, RMS 0.0018 rad)", _k("flexible-joint", "rule-adrc", "max_abs_error_steady"), _G3),
    ("(0.00269 rad, RMS 0.0018 rad)", _k("flexible-joint", "rule-adrc", "rms_error_steady"), _G3),
    ("(0.21 N m steady, 3.13 N m peak)", _k("flexible-joint", "rule-adrc", "max_abs_u_steady"), _G3),
    ("(0.21 N m steady, 3.13 N m peak)", _k("flexible-joint", "rule-adrc", "max_abs_u"), _G3),
    ("(0.000254 m against 2.45e-05 m and 3.07e-05 m)",
     _k("friction-mass", "rule-proposed", "max_abs_error_steady"), _G3),
    ("(0.000254 m against 2.45e-05 m and 3.07e-05 m)", _k("friction-mass", "rule-pid", "max_abs_error_steady"), _G3),
    ("(0.000254 m against 2.45e-05 m and 3.07e-05 m)", _k("friction-mass", "rule-bsc", "max_abs_error_steady"), _G3),
    ("Its RMS (4.5e-05 m)", _k("friction-mass", "rule-proposed", "rms_error_steady"), _G3),
    ("ADRC's error (0.00171 m)", _k("friction-mass", "rule-adrc", "max_abs_error_steady"), _G3),
    ("(7819 steps/s on the flexible joint, 9200 on the EHS)",
     _k("flexible-joint", "rule-proposed", "steps_per_simulated_s"), _F0),
    ("(7819 steps/s on the flexible joint, 9200 on the EHS)", _k("ehs", "rule-proposed", "steps_per_simulated_s"), _F0),
    ("takes between 2549", _k("friction-mass", "rule-bsc", "steps_per_simulated_s"), _F0),
    ("and 3072 steps/s", _k("friction-mass", "rule-pid", "steps_per_simulated_s"), _F0),
] if (ROOT / EXP).exists()]

# docs/digital.md, the rate a retuned design needs (benchmarks/sampling.py tune-at-ts and euler-margin)
_DG = "docs/digital/"
_E2 = lambda v: f"{v:.2e}".replace("e-0", "e-")  # noqa: E731
_TAB = ("| 10 kHz | 5.49e-6 m (tau = 2e-4 s, delta = 800) | 5.49e-6 m | 1.51e-6 m | 4.83e-6 m |",
        "| 5 kHz | 9.55e-6 m (tau = 4e-4 s, delta = 600) | 1.03e-5 m | 3.20e-6 m | 9.33e-6 m |")
QUOTES += [("docs/digital.md", text, _DG + kept, key, fmt) for text, kept, key, fmt in [
    ("(LSB 7.63e-6 m).", "sensor_tuned_16bit.json", "sensor_lsb_m", _E2),
    ("(LSB 6.41e-6 m) |", "sensor_tuned_16bit_span.json", "sensor_lsb_m", _E2),
    ("is 4.60e-7 m.", "sensor_tuned_16bit.json", "continuous_designed", _E2),
    (_TAB[0], "sensor_tuned_16bit.json", "best_per_rate", lambda v: _E2(v["10000.0"]["max_abs_error_steady"])),
    (_TAB[0], "sensor_tuned_16bit.json", "rows.1.max_abs_error_steady", _E2),
    (_TAB[0], "sensor_tuned_exact_y.json", "rows.0.max_abs_error_steady", _E2),
    (_TAB[0], "sensor_tuned_16bit_span.json", "rows.0.max_abs_error_steady", _E2),
    (_TAB[1], "sensor_tuned_16bit.json", "best_per_rate", lambda v: _E2(v["5000.0"]["max_abs_error_steady"])),
    (_TAB[1], "sensor_tuned_16bit.json", "rows.10.max_abs_error_steady", _E2),
    (_TAB[1], "sensor_tuned_exact_y.json", "rows.1.max_abs_error_steady", _E2),
    (_TAB[1], "sensor_tuned_16bit_span.json", "rows.1.max_abs_error_steady", _E2),
    ("input peaks at 233 V instead of 50 V", "sensor_tuned_16bit_span.json", "rows.0.max_abs_u", _F0),
    ("input peaks at 233 V instead of 50 V", "sensor_tuned_16bit.json", "rows.1.max_abs_u", _F0),
    ("1.02 at delta = 300,", "euler_margin.json", "rows.0.euler_amplification.1000.ndso", lambda v: f"{v:.2f}"),
    ("1.09 at 700,", "euler_margin.json", "rows.2.euler_amplification.1000.ndso", lambda v: f"{v:.2f}"),
    ("1.27 at 1000", "euler_margin.json", "rows.3.euler_amplification.1000.ndso", lambda v: f"{v:.2f}"),
    ("3.51 at 2000", "euler_margin.json", "rows.5.euler_amplification.1000.ndso", lambda v: f"{v:.2f}"),
    ("10 kHz it is 1.00 for delta", "euler_margin.json", "rows.5.euler_amplification.5000.ndso", lambda v: f"{v:.2f}"),
    ("10 kHz it is 1.00 for delta", "euler_margin.json", "rows.5.euler_amplification.10000.ndso", lambda v: f"{v:.2f}"),
    ("real parts of -26 /s or less", "euler_margin.json", "rows.0.max_real_part_nonzero.ndso",
     lambda v: f"{v:.0f}"),
    ("real parts of -26 /s or less", "euler_margin.json", "rows",
     lambda v: f"{max(r['max_real_part_nonzero']['ndso'] for r in v):.0f}"),
    ("for delta = 700 (1.00)", "euler_margin.json", "rows.2.euler_amplification.2000.ndso", lambda v: f"{v:.2f}"),
    ("At 2 kHz, 2 lanes leave the valid", "sensor_tuned_16bit_low_rates.json", "rows",
     lambda v: str(sum(r["rate_hz"] == 2000 and r["result"] == 1 for r in v))),
    ("and 4 exhaust the step budget", "sensor_tuned_16bit_low_rates.json", "rows",
     lambda v: str(sum(r["rate_hz"] == 2000 and r["result"] == 2 for r in v))),
    ("At 1 kHz all 6", "sensor_tuned_16bit_low_rates.json", "rows",
     lambda v: str(sum(r["rate_hz"] == 1000 and r["result"] == 2 for r in v))),
]]


# docs/own-plant.md, the design rule's reasons (benchmarks/design_rule.py)
DR = "docs/design_rule.json"
_E2S = lambda v: f"{v:.2e}".replace("e-0", "e-").replace("e+0", "e+")  # noqa: E731
_S1 = "step1.runs.vlimit_rule."
_PP = "pid.paper_pid."
_E1 = lambda v: f"{v:.1e}".replace("e-0", "e-")  # noqa: E731


def _d_err(runs):  # how much the step-1 disturbance estimate alone moves the rule's error
    return abs(runs["rule"]["max_abs_error_steady"] - runs["step1_disturbance_estimate_only"]["max_abs_error_steady"])


QUOTES += [("docs/own-plant.md", text, DR, key, fmt) for text, key, fmt in [
    ("about 2 minutes on a shared 2-core", "total_wall_s", lambda v: f"{v / 60:.0f}"),
    ("each run one `ej.simulate` call over 4 s", "step1.t1_s", _F0),
    ("each run one `ej.simulate` call over 4 s", "pid.t1_s", _F0),
    ("`rtol = atol = 1e-9` on scaled states", "step1.solver.rtol", lambda v: f"{v:.0e}".replace("e-0", "e-")),
    ("`rtol = atol = 1e-9` on scaled states", "step1.solver.atol", lambda v: f"{v:.0e}".replace("e-0", "e-")),
    ("without step-1 estimates the loop tracks to 1.03e-4", _S1 + "rule.max_abs_error_steady", _E2S),
    ("it diverges\n  when the virtual controls are limited to the range itself",
     "step1.runs.vlimit_range.step1_network_and_disturbance_estimate.result",
     lambda v: "diverges" if v == 1 else f"result {v}"),
    ("the rule's\n  limits (three times the range)", "step1.vlimit.rule_over_range",
     lambda v: "three" if all(abs(x - 3.0) < 1e-12 for x in v) else str(v)),
    ("it tracks to 9.88e-5 but", _S1 + "step1_network_and_disturbance_estimate.max_abs_error_steady", _E2S),
    ("2.42e+3 instead of 1.20e+3", _S1 + "step1_network_and_disturbance_estimate.max_abs_u", _E2S),
    ("2.42e+3 instead of 1.20e+3", _S1 + "rule.max_abs_u", _E2S),
    ("input range is `+-50`", "step1.input_range", lambda v: f"{v[1]:.0f}"),
    ("changes the error by 3.4e-9", "step1.runs.vlimit_rule", lambda v: _E1(_d_err(v))),
    ("= 0.18 w_c` (the largest", "slope.steps.step2.estimate_over_bandwidth", lambda v: f"{v:.2f}"),
    ("0.164 w_c at step 2, 0.179 w_c at step 3", "slope.steps.step2.max_slope_over_bandwidth", lambda v: f"{v:.3f}"),
    ("0.164 w_c at step 2, 0.179 w_c at step 3", "slope.steps.step3.max_slope_over_bandwidth", lambda v: f"{v:.3f}"),
    ("(`Ki = 1e4`, `Kd = 0.01`)", _PP + "gains.Ki", lambda v: f"{v:.0e}".replace("e+0", "e")),
    ("(`Ki = 1e4`, `Kd = 0.01`)", _PP + "gains.Kd", lambda v: f"{v:g}"),
    ("raised in steps of 10", _PP + "scan", lambda v: f"{v[1]['Kp'] - v[0]['Kp']:.0f}"),
    ("Kp = 450\n  tracks at 5.31e-4 m", _PP + "at_kp_450.max_abs_error_steady", _E2S),
    ("Kp = 450\n  tracks at", _PP + "at_kp_450.tracks", lambda v: "tracks" if v else "does not track"),
    ("Kp = 520 is the last that tracks", _PP + "onset_Kp.last_tracking", _F0),
    ("from Kp = 530 the\n  error carries a 153 Hz oscillation", _PP + "onset_Kp.first_not_tracking", _F0),
    ("from Kp = 530 the\n  error carries a 153 Hz oscillation", _PP + "onset_Kp.first_not_tracking_is_limit_cycle",
     lambda v: "oscillation" if v else "no limit cycle"),
    ("from Kp = 530 the\n  error carries a 153 Hz oscillation",
     _PP + "at_kp_530.oscillation.above_cutoff_peak_frequency_hz", _F0),
    ("(Kp = 540: 2.61e-3 m)", _PP + "at_kp_540.max_abs_error_steady", _E2S),
    ("loses stability only at Kp = 1213 (at 152 Hz)", _PP + "linear_limit_Kp", _F0),
    ("loses stability only at Kp = 1213 (at 152 Hz)", _PP + "linear_limit.crossing_frequency_hz", _F0),
    ("breaks at 0.44\n  of the linear limit", _PP + "first_not_tracking_over_linear_limit", lambda v: f"{v:.2f}"),
    ("(Kp = 394, a linear gain margin of\n  3.05)", "pid.rule_pid.gains.Kp", _F0),
    ("(Kp = 394, a linear gain margin of\n  3.05)", "pid.rule_pid.linear_gain_margin", lambda v: f"{v:.2f}"),
    ("scaled by 1.3 and oscillates at 1.35", "pid.rule_pid.onset_scale.last_tracking", lambda v: f"{v:g}"),
    ("scaled by 1.3 and oscillates at 1.35", "pid.rule_pid.onset_scale.first_not_tracking", lambda v: f"{v:g}"),
    ("content above 20 Hz reaches a\n  tenth", "pid.limit_cycle_criterion", lambda v: v.split()[4]),
]]

# docs/benchmarks.md, "The loop's continuous adjoint", against docs/adjoint_gradient.json and docs/adjoint_accuracy.json
ADJ, ACC = "docs/adjoint_gradient_before_loops.json", "docs/adjoint_accuracy.json"  # ADJ: before one function per loop
ADJ_NOW = "docs/adjoint_gradient.json"
_AH = "horizons.{} s.rows.{}."
_A1, _A2 = "adjoint, dt 250 us", "adjoint, dt 125 us"


def _cpu_wall(v):
    return f"{v:#.3g}"


def _megabytes(v):
    return f"{v / 1e6:.3g}" if v < 1e9 else f"{v / 1e6:.0f}"


_ADJ_ROWS = [
    ("| the cost alone (forward) | 0.192 (0.192) | 1 | | 0.487 (0.486) | 1 | |", "forward",
     ("cpu_s", "wall_s")),
    ("| reverse mode through the solver | 1.24 (1.07) | 6.44 | 3.4e-05 | 3.33 (2.86) | 6.84 | 1.1e-04 |", "reverse",
     ("cpu_s", "wall_s", "over_forward_cpu", "max_diff_vs_central_differences_relative_to_largest")),
    ("| `ExponentialAdjoint()` (dt 2.5e-4 s) | 0.331 (0.289) | 1.72 | 1.0e-04 | 0.912 (0.797) | 1.87 | 1.9e-04 |", _A1,
     ("cpu_s", "wall_s", "over_forward_cpu", "max_diff_vs_central_differences_relative_to_largest")),
    ("| `ExponentialAdjoint(1.25e-4)` | 0.458 (0.380) | 2.38 | 3.8e-05 | 1.05 (0.879) | 2.15 | 1.2e-04 |", _A2,
     ("cpu_s", "wall_s", "over_forward_cpu", "max_diff_vs_central_differences_relative_to_largest")),
    ("| reverse mode, 16 starts vmapped, per start | 0.339 | | | 0.861 | | |", "reverse, 16 starts",
     ("cpu_s_per_start",)),
    ("| `ExponentialAdjoint()`, 16 starts vmapped, per start | 0.208 | | | 0.548 | | |", _A1 + ", 16 starts",
     ("cpu_s_per_start",)),
    ("| `ExponentialAdjoint(block=10**9)` (one block) | 0.507 (0.441) | 2.64 | 1.0e-04 | 1.05 (0.913) | 2.17 | 1.9e-04 |",
     _A1 + ", one block", ("cpu_s", "wall_s", "over_forward_cpu", "max_diff_vs_central_differences_relative_to_largest")),
]
_ADJ_MEM = [("| reverse mode through the solver | 0.707 | 0.883 | 10.5 | 13.0 |", "reverse"),
            ("| `ExponentialAdjoint()` (blocks of 64) | 4.22 | 8.34 | 72.7 | 145 |", _A1),
            ("| `ExponentialAdjoint(block=10**9)` (one block) | 87.6 | 175 | 1402 | 2804 |", _A1 + ", one block")]
_ADJ_FMT = {"over_forward_cpu": lambda v: f"{v:.2f}", "max_diff_vs_central_differences_relative_to_largest":
            lambda v: f"{v:.1e}"}
_FD = "compiled peer: one-sided finite-difference gradient in 7 gains (8 LSODA solves)"
_ACC_ROWS = [("| PID, 0.4 s | 1.4e-03 | 1.7e-04 | 2.4e-05 | Kp | 4.8e-04 |", "pid, 400 ms"),
             ("| PID, 0.7 s | 3.5e-03 | 7.3e-03 | 3.1e-03 | Kp | 1.9e-02 |", "pid, 700 ms"),
             ("| proposed-revised (5 gains), 0.3 s | 4.7e-03 | 2.7e-03 | 9.1e-04 | kappa2 | 2.5e-02 |",
              "proposed-revised, 300 ms"),
             ("| proposed-revised (5 gains), 1 s | 1.3e-04 | 7.2e-06 | 5.4e-06 | omega3 | 3.3e-05 |",
              "proposed-revised, 1000 ms")]
ACC_MID = "docs/adjoint_accuracy_midpoint.json"
QUOTES += [
    ("docs/benchmarks.md", row, ADJ, _AH.format(h, name) + key, _ADJ_FMT.get(key, _cpu_wall))
    for row, name, keys in _ADJ_ROWS for h in (1, 2) for key in keys
] + [
    ("docs/benchmarks.md", f"| compiled peer: one-sided finite differences (8 LSODA solves) | {a} | | | {b} | | |",
     ADJ, _AH.format(h, _FD) + "cpu_s", _cpu_wall) for h, (a, b) in [(1, ("0.309", "0.568")), (2, ("0.309", "0.568"))]
] + [
    ("docs/benchmarks.md", row, ADJ, _AH.format(h, name + starts) + "xla_temp_bytes", _megabytes)
    for row, name in _ADJ_MEM for h in (1, 2) for starts in ("", ", 16 starts")
] + [
    ("docs/benchmarks.md", row, ACC, f"cases.{case}.by_step.{step}.max_diff_relative_to_largest", lambda v: f"{v:.1e}")
    for row, case in _ACC_ROWS for step in ("250000 ns", "62500 ns", "15625 ns")
] + [
    ("docs/benchmarks.md", row, ACC, f"cases.{case}.by_step.250000 ns.worst_gain", str) for row, case in _ACC_ROWS
] + [
    ("docs/benchmarks.md", row, ACC_MID, f"cases.{case}.by_step.250000 ns.max_diff_relative_to_largest",
     lambda v: f"{v:.1e}") for row, case in _ACC_ROWS
] + [
    ("docs/benchmarks.md", text, f, "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}")
    for text, f in [("load average 1.4 at the start: Dopri8 at rtol", ACC)]
] + [
    ("docs/benchmarks.md", text, ADJ, key, fmt) for text, key, fmt in [
        ("[`adjoint_gradient_before_loops.json`](adjoint_gradient_before_loops.json)\n(load average 1.2 at its start",
         "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
        ("run, against 6.44x and 6.84x for reverse mode", _AH.format(1, "reverse") + "over_forward_cpu",
         lambda v: f"{v:.2f}"),
        ("run, against 6.44x and 6.84x for reverse mode", _AH.format(2, "reverse") + "over_forward_cpu",
         lambda v: f"{v:.2f}"),
        ("compiled peer's finite differences on one core (0.208 against 0.309 s over 1 s,",
         _AH.format(1, _A1 + ", 16 starts") + "cpu_s_per_start", _cpu_wall),
        ("compiled peer's finite differences on one core (0.208 against 0.309 s over 1 s,", _AH.format(1, _FD) + "cpu_s",
         _cpu_wall),
        ("0.548 against 0.568 s over 2 s). One configuration", _AH.format(2, _A1 + ", 16 starts") + "cpu_s_per_start",
         _cpu_wall),
        ("0.548 against 0.568 s over 2 s). One configuration", _AH.format(2, _FD) + "cpu_s", _cpu_wall),
        ("peer's (0.331 against 0.309 s, 0.912 against 0.568 s)", _AH.format(1, _A1) + "cpu_s", _cpu_wall),
        ("peer's (0.331 against 0.309 s, 0.912 against 0.568 s)", _AH.format(2, _A1) + "cpu_s", _cpu_wall),
        ("against 16.0 s over 1 s)", _AH.format(1, "reverse") + "first_call_s", lambda v: f"{v:.1f}"),
        ("takes less than reverse mode's (10.2", _AH.format(1, _A1) + "first_call_s", lambda v: f"{v:.1f}"),
    ]
]

TUNE_T = "docs/tune_timing.json"
_TR, _TA = "settings.reverse mode (--gradient reverse).", "settings.continuous adjoint (--gradient adjoint, the default)."
_TROW_R = "| reverse mode (`--gradient reverse`) | 42.1 | 46.0 | 28.9, 30.7 | 0.20542 |"
_TROW_A = "| continuous adjoint (`--gradient adjoint`, the default) | 31.9 | 38.2 | 19.7, 19.1 | 0.20542 |"
QUOTES += [
    ("docs/benchmarks.md", text, TUNE_T, key, fmt) for text, key, fmt in [
        *[(row, pre + key, fmt) for row, pre in ((_TROW_R, _TR), (_TROW_A, _TA)) for key, fmt in [
            ("median_wall_s", lambda v: f"{v:.1f}"), ("median_cpu_s", lambda v: f"{v:.1f}"),
            ("runs.0.tune_wall_time_s", lambda v: f"{v:.1f}"), ("runs.1.tune_wall_time_s", lambda v: f"{v:.1f}"),
            ("runs.0.cost_history.15", lambda v: f"{v:.5f}"), ("runs.1.cost_history.15", lambda v: f"{v:.5f}")]],
        ("Medians of 2 rounds, the two in turn (load average 1.0 at", "machine.load_average_1_5_15_min_at_start.0",
         lambda v: f"{v:.1f}"),
        ("command takes 1.32x less wall time", "reverse_over_adjoint_wall", lambda v: f"{v:.2f}"),
        ("within 4.0e-06 (relative)", "largest_relative_difference_of_the_cost_histories", lambda v: f"{v:.1e}"),
        ("tuned gains within 5.0e-05", "largest_relative_difference_of_the_tuned_gains", lambda v: f"{v:.1e}"),
    ]
]


QUOTES.append(("README.md", "operation, which makes one configuration's run about 4x cheaper", "docs/small_loops.json",
               "xla_default_over_chosen.simulate, 4 s.warm_cpu_s", lambda v: f"{v:.0f}"))
QUOTES.append(("docs/sweeps-and-tuning.md", "`ehsjax tune` takes 1.3x less time with it", TUNE_T,
               "reverse_over_adjoint_wall", lambda v: f"{v:.1f}"))


# docs/benchmarks.md, "XLA's CPU emitters", against docs/cpu_emitters.json
EMI = "docs/cpu_emitters.json"
_EL, _EM = "settings.LLVM IR emitters (what import ehsjax selects).", "settings.MLIR emitters (XLA's default)."
_EROWS = [("| `simulate`, 4 s | 6.39 | 8.19 | 1.28 | 1.66 | 1.67 | 1.01 |", "simulate, 4 s"),
          ("| `sweep`, 64 configurations x 1 s (both devices) | 12.01 | 14.38 | 1.20 | 4.09 | 4.63 | 1.13 |",
           "sweep, 64 x 1 s"),
          ("| reverse-mode gradient in 7 gains, 1 s | 16.21 | 19.63 | 1.21 | 1.81 | 1.89 | 1.04 |",
           "reverse-mode gradient, 1 s")]
QUOTES += [
    ("docs/benchmarks.md", row, EMI, f"{prefix}{key}.median_{m}", fmt)
    for row, key in _EROWS for prefix in (_EL, _EM)
    for m, fmt in (("first_call_s", lambda v: f"{v:.2f}"), ("warm_cpu_s", lambda v: f"{v:.3g}"))
] + [
    ("docs/benchmarks.md", row, EMI, f"mlir_over_llvm.{key}.{m}", lambda v: f"{v:.2f}")
    for row, key in _EROWS for m in ("first_call_s", "warm_cpu_s")
] + [
    ("docs/benchmarks.md", text, EMI, key, fmt) for text, key, fmt in [
        ("[`cpu_emitters.json`](cpu_emitters.json) (load average 0.6 at", "machine.load_average_1_5_15_min_at_start.0",
         lambda v: f"{v:.1f}"),
        ("error signal by at most 1.0e-11 m", "answers_compared.simulate_error_signal_max_abs_diff_m",
         lambda v: f"{v:.1e}"),
        ("steady RMS errors by 2.7e-08", "answers_compared.sweep_rms_error_steady_max_relative_diff",
         lambda v: f"{v:.1e}"),
        ("the gradient by 4.2e-07", "answers_compared.gradient_max_diff_relative_to_largest", lambda v: f"{v:.1e}"),
    ]
]


TSR = "docs/tolerance_search.json"
_sp = lambda v: f"{v:,.0f}".replace(",", " ")  # noqa: E731

# docs/benchmarks.md, "Choosing the solver": the tight references' steps, against docs/solver_choice.json
SCH = "docs/solver_choice.json"
QUOTES += [("docs/benchmarks.md", text, SCH, key, _sp) for text, key in [
    ("unscaled; 32 792 to\n598 401 steps)", "references.pid.attempts.0.steps"),
    ("unscaled; 32 792 to\n598 401 steps)", "references.bsc.attempts.0.steps"),
    ("on the scaled states; 183 800 steps)", "references.proposed-valve.attempts.1.steps"),
]]

QUOTES += [("docs/sweeps-and-tuning.md", text, TSR, key, fmt) for text, key, fmt in [
    ("configurations with its 7 gains +-20 % around the defaults, t1 = 1 s (load\naverage 0.8",
     "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
    ("The search took 28.5 s", "search.wall_s_including_compile", lambda v: f"{v:.1f}"),
    ("(2.5e-08 m and 2.2e-08 m, the loop as given 1.9e-09 m)", "search.rows.1.max_abs_e_minus_e_ref",
     lambda v: f"{v:.1e}"),
    ("(2.5e-08 m and 2.2e-08 m, the loop as given 1.9e-09 m)", "search.rows.2.max_abs_e_minus_e_ref",
     lambda v: f"{v:.1e}"),
    ("(2.5e-08 m and 2.2e-08 m, the loop as given 1.9e-09 m)", "search.rows.0.max_abs_e_minus_e_ref",
     lambda v: f"{v:.1e}"),
    ("so it answered rtol = 1e-07", "search.rtol", lambda v: f"{v:.0e}"),
    ("64 of 64 within 1e-8 m", "every_member.summary.found.within", lambda v: f"{v}"),
    ("64 of 64 within 1e-8 m", "every_member.summary.found.of", lambda v: f"{v}"),
    ("(worst 5.1e-09 m;", "every_member.summary.found.worst_max_abs_e_minus_e_ref", lambda v: f"{v:.1e}"),
    ("median 4 814 steps against\n  7 467 at the default", "every_member.summary.found.median_steps", _sp),
    ("median 4 814 steps against\n  7 467 at the default", "every_member.summary.default.median_steps", _sp),
    ("0.0394 CPU s per configuration against 0.0562", "sweep.found.cpu_s_per_configuration", lambda v: f"{v:.4f}"),
    ("0.0394 CPU s per configuration against 0.0562", "sweep.default.cpu_s_per_configuration",
     lambda v: f"{v:.4f}"),
    ("1.43x less", "sweep.default_over_found_cpu", lambda v: f"{v:.2f}"),
    ("at\n  most 3.5e-06 (relative)", "sweep.largest_relative_metric_difference.rms_error_steady",
     lambda v: f"{v:.1e}"),
]]
QUOTES += [("README.md", text, TSR, key, fmt) for text, key, fmt in [
    ("answered 1e-7, all 64 stayed", "every_member.summary.found.within", lambda v: f"{v}"),
    ("it answered 1e-7, all 64", "search.rtol", lambda v: f"{v:.0e}".replace("e-0", "e-")),
    ("the sweep took 1.43x less CPU time", "sweep.default_over_found_cpu", lambda v: f"{v:.2f}"),
]]


# docs/benchmarks.md, "First calls", against docs/first_calls.json
FCS = "docs/first_calls.json"
_FN, _FB = "calls.installed.", "calls./tmp/wt_parent."
_FROWS = [("| `simulate`, 4 s | 5.54 | 6.12 | 1.10 | 1.61 | 1.61 |", "simulate"),
          ("| `sweep`, 8 x 1 s | 8.42 | 10.94 | 1.30 | 0.41 | 0.62 |", "sweep"),
          ("| `tune`, 3 steps, 1 s | 24.42 | 27.22 | 1.11 | 5.91 | 25.97 |", "tune"),
          ("| `tune_robust`, 2 steps, 4 plants, 0.5 s | 10.16 | 11.53 | 1.14 | 1.14 | 10.86 |", "tune_robust")]


def _first_call_table(kept: str, rows, value_keys, ratio_key: str) -> list:
    """The quote rows of a table of first calls: in each row, every value key and the ratio
    (formats of the call's `kind`), to 2 decimals."""
    return [("docs/benchmarks.md", row, kept, key.format(kind=kind), lambda v: f"{v:.2f}")
            for row, kind in rows for key in (*value_keys, ratio_key)]


QUOTES += _first_call_table(FCS, _FROWS, [p + "{kind}." + m for p in (_FN, _FB) for m in ("first_call_s", "second_call_s")],
                            "first_call_ratio_compared_over_installed.{kind}") + [
    ("docs/benchmarks.md", "[`first_calls.json`](first_calls.json) (load average 1.3 at", FCS,
     "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
    ("docs/benchmarks.md", "this first call 1.10x faster", FCS, "first_call_ratio_compared_over_installed.simulate",
     lambda v: f"{v:.2f}"),
    ("docs/sweeps-and-tuning.md", "took 24.4 s the first time and 5.9 s the second", FCS,
     _FN + "tune.first_call_s", lambda v: f"{v:.1f}"),
    ("docs/sweeps-and-tuning.md", "took 24.4 s the first time and 5.9 s the second", FCS,
     _FN + "tune.second_call_s", lambda v: f"{v:.1f}"),
]


# docs/benchmarks.md, "Compiled programs kept between processes", against docs/first_calls_cache.json
FCC = "docs/first_calls_cache.json"
_CN, _CB = "calls.installed ({} cache).", "calls./tmp/before ({} cache)."
_CROWS = [("| `simulate`, 4 s | 6.53 | 4.23 | 0.65 | 7.15 | 7.20 |", "simulate"),
          ("| `sweep`, 8 x 1 s | 9.78 | 7.25 | 0.74 | 10.04 | 10.76 |", "sweep"),
          ("| `tune`, 3 steps, 1 s | 28.46 | 17.59 | 0.62 | 30.97 | 31.64 |", "tune"),
          ("| `tune_robust`, 2 steps, 4 plants, 0.5 s | 12.05 | 8.13 | 0.67 | 12.40 | 14.08 |", "tune_robust")]
QUOTES += _first_call_table(FCC, _CROWS, [p.format(m) + "{kind}.first_call_s" for p in (_CN, _CB) for m in ("cold", "warm")],
                            "warm_over_cold_first_call.installed.{kind}") + [
    ("docs/benchmarks.md", "[`first_calls_cache.json`](first_calls_cache.json) (load average 1.4 at", FCC,
     "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
    ("README.md", "first call took 4.2 s with the cache filled", FCC, _CN.format("warm") + "simulate.first_call_s",
     lambda v: f"{v:.1f}"),
    ("README.md", "against 6.5 s with it empty", FCC, _CN.format("cold") + "simulate.first_call_s",
     lambda v: f"{v:.1f}"),
    ("docs/index.md", "took 4.2 s with the cache filled", FCC, _CN.format("warm") + "simulate.first_call_s",
     lambda v: f"{v:.1f}"),
    ("docs/index.md", "filled against 6.5 s", FCC, _CN.format("cold") + "simulate.first_call_s",
     lambda v: f"{v:.1f}"),
    ("docs/sweeps-and-tuning.md", "took 17.6 s instead of 28.5 s", FCC, _CN.format("warm") + "tune.first_call_s",
     lambda v: f"{v:.1f}"),
    ("docs/sweeps-and-tuning.md", "took 17.6 s instead of 28.5 s", FCC, _CN.format("cold") + "tune.first_call_s",
     lambda v: f"{v:.1f}"),
]

# docs/benchmarks.md, `ehsjax tune` with the cache, against docs/tune_timing_cache.json
TTC = "docs/tune_timing_cache.json"
_TREV, _TADJ = ("settings.reverse mode (--gradient reverse), {} cache.",
                "settings.continuous adjoint (--gradient adjoint, the default), {} cache.")
_TC_R = "| reverse mode (`--gradient reverse`) | 52.2 | 42.9 | 0.82 | 61.7 | 50.6 |"
_TC_A = "| continuous adjoint (`--gradient adjoint`, the default) | 24.0 | 18.0 | 0.75 | 33.9 | 25.2 |"
QUOTES += [
    ("docs/benchmarks.md", row, TTC, prefix.format(mode) + f"median_{what}_s", lambda v: f"{v:.1f}")
    for row, prefix in [(_TC_R, _TREV), (_TC_A, _TADJ)]
    for mode in ("cold", "warm") for what in ("wall", "cpu")
] + [
    ("docs/benchmarks.md", _TC_R, TTC, "warm_over_cold_wall.reverse mode (--gradient reverse)", lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", _TC_A, TTC, "warm_over_cold_wall.continuous adjoint (--gradient adjoint, the default)",
     lambda v: f"{v:.2f}"),
    ("docs/benchmarks.md", "docs/tune_timing_cache.json`, load average 0.4 at", TTC,
     "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
]

# docs/benchmarks.md, "Every peer in one run": the run before the current one, and the adjoint's rows
CLC_EARLIER = "docs/closed_loop_cost_earlier.json"
_ADJ_ROW = "ehsjax gradient in 7 gains, continuous adjoint"
QUOTES += [
    ("docs/benchmarks.md", text, f, key, fmt) for text, f, key, fmt in [
        ("[`closed_loop_cost_earlier.json`](closed_loop_cost_earlier.json) (load 0.3 at", CLC_EARLIER,
         "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
        ("slower machine of the same kind (the compiled peer 0.0479 CPU s over 1 s", CLC_EARLIER,
         f"table.0.rows.{PEER}.cpu_s", lambda v: f"{v:.4f}"),
        ("there, 0.0341 here)", CLC_BL, f"table.0.rows.{PEER}.cpu_s", lambda v: f"{v:.4f}"),
        ("sweep against the compiled peer, 0.784x to 1.077x)", CLC_EARLIER,
         "table.1.ratios.batched_throughput_per_machine_over_compiled_one_process_per_core", lambda v: f"{v:.3f}"),
        ("sweep against the compiled peer, 0.784x to 1.077x)", CLC_BL,
         "table.1.ratios.batched_throughput_per_machine_over_compiled_one_process_per_core", lambda v: f"{v:.3f}"),
        *[(text, CLC_EARLIER, f"table.{i}.ratios.{key}", fmt) for i in (0, 1) for text, key, fmt in [
            ("there the batch was 0.871x (1 s) and 0.784x (2 s) the compiled",
             "batched_throughput_per_machine_over_compiled_one_process_per_core", lambda v: f"{v:.3f}"),
            ("peer and 62.7x and 53.9x scipy", "scipy_over_batched_per_config_cpu", lambda v: f"{v:.1f}"),
            ("and 0.953x and 1.51x the compiled peer at",
             "matched_accuracy_batched_throughput_per_machine_over_compiled_one_process_per_core",
             lambda v: f"{v:.3g}")]],
        *[(text, CLC_BL, f"table.{i}.ratios.{key}", lambda v: f"{v:.2f}") for i in (0, 1) for text, key in [
            ("`tune`'s default gradient, costs 1.65x (1 s) and 1.55x (2 s) a forward run",
             "adjoint_gradient_over_forward_cpu"),
            ("and the compiled peer's finite differences cost 1.04x and 1.06x as much on one",
             "compiled_fd_gradient_over_ehsjax_adjoint_gradient_cpu"),
            ("vmapped over 4 starts, 1.11x and 1.12x as much per start as the adjoint",
             "compiled_fd_gradient_over_ehsjax_batched_adjoint_gradient_per_start_cpu")]],
        ("(0.243 against 0.269 s over 1 s)", CLC_BL, f"table.0.rows.{_ADJ_ROW}, 4 starts vmapped (per start).cpu_s",
         lambda v: f"{v:.3f}"),
        ("(0.243 against 0.269 s over 1 s)", CLC_BL,
         "table.0.rows.compiled peer: one-sided finite-difference gradient in 7 gains (8 LSODA solves).cpu_s",
         lambda v: f"{v:.3f}"),
    ]
]


# docs/certificates.md, "Robust tuning", against docs/robust_tune_timing.json
_RTT = "docs/robust_tune_timing.json"
_RTT_REV, _RTT_ADJ = ("settings.reverse mode (adjoint=RecursiveCheckpointAdjoint()).",
                      "settings.continuous adjoint (adjoint=None, the default).")
QUOTES += [("docs/certificates.md", text, _RTT, key, fmt) for text, key, fmt in [
    ("average 1.0 at the start; another machine", "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
    ("52.1 s wall with the adjoint against 78.1 s in reverse mode", _RTT_ADJ + "median_wall_s", lambda v: f"{v:.1f}"),
    ("52.1 s wall with the adjoint against 78.1 s in reverse mode", _RTT_REV + "median_wall_s", lambda v: f"{v:.1f}"),
    ("42.6 against 64.9 s)", _RTT_ADJ + "runs.0.tune_wall_time_s", lambda v: f"{v:.1f}"),
    ("42.6 against 64.9 s)", _RTT_REV + "runs.0.tune_wall_time_s", lambda v: f"{v:.1f}"),
    ("The cost histories agree within 3.1e-06 (relative)", "largest_relative_difference_of_the_cost_histories",
     lambda v: f"{v:.1e}"),
    ("the tuned\ngains within 2.5e-05,", "largest_relative_difference_of_the_tuned_gains", lambda v: f"{v:.1e}"),
]] + [("docs/certificates.md", "two took 67.1 s and 127.0 s.", "docs/robust_tune_timing_before_loops.json", key,
       lambda v: f"{v:.1f}") for key in (_RTT_ADJ + "median_wall_s", _RTT_REV + "median_wall_s")
] + [("docs/benchmarks.md", "certificates.md#robust-tuning): 52 against 78 s", _RTT, key, lambda v: f"{v:.0f}")
      for key in (_RTT_ADJ + "median_wall_s", _RTT_REV + "median_wall_s")]

# docs/benchmarks.md, "One compiled function per loop", against docs/small_loops.json
SML = "docs/small_loops.json"
_SML_ONE, _SML_XLA = "settings.one function per loop (what import ehsjax selects).", "settings.XLA's default threshold, 1 024 bytes."
_SML_ROWS = [("| `simulate`, 4 s |", "simulate, 4 s"),
             ("| `sweep`, 64 configurations x 1 s (both devices) |", "sweep, 64 x 1 s"),
             ("| reverse-mode gradient in 7 gains, 1 s |", "reverse-mode gradient, 1 s"),
             ("| `ExponentialAdjoint()` gradient in 7 gains, 1 s |", "adjoint gradient, 1 s")]


def _sml_row(start: str) -> str:
    text = (ROOT / "docs/benchmarks.md").read_text(encoding="utf-8")
    return next((line for line in text.splitlines() if line.startswith(start)), start)


QUOTES += [
    ("docs/benchmarks.md", _sml_row(start), SML, f"{setting}{key}.{m}", fmt)
    for start, key in _SML_ROWS
    for setting in (_SML_ONE, _SML_XLA)
    for m, fmt in (("median_first_call_s", lambda v: f"{v:.2f}"), ("median_warm_cpu_s", lambda v: f"{v:.3g}"))
] + [
    ("docs/benchmarks.md", _sml_row(start), SML, f"xla_default_over_chosen.{key}.warm_cpu_s", lambda v: f"{v:.2f}")
    for start, key in _SML_ROWS
] + [
    ("docs/benchmarks.md", text, SML, key, fmt) for text, key, fmt in [
        ("[`small_loops.json`](small_loops.json) (load average 0.8 at the start)",
         "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}"),
        ("the simulation's error signal by at most\n2.3e-11 m", "answers_compared.simulate_error_signal_max_abs_diff_m",
         lambda v: f"{v:.1e}"),
        ("the sweep members' steady RMS errors by 2.7e-08 (relative)",
         "answers_compared.sweep_rms_error_steady_max_relative_diff", lambda v: f"{v:.1e}"),
        ("reverse-mode gradient by 2.3e-07 and the adjoint's by 5.9e-09 of the largest",
         "answers_compared.gradient_max_diff_relative_to_largest", lambda v: f"{v:.1e}"),
        ("reverse-mode gradient by 2.3e-07 and the adjoint's by 5.9e-09 of the largest",
         "answers_compared.adjoint_gradient_max_diff_relative_to_largest", lambda v: f"{v:.1e}"),
        ("`simulate` 4.33x, and reverse mode", "xla_default_over_chosen.simulate, 4 s.warm_cpu_s", lambda v: f"{v:.2f}"),
        ("small steps, 8.44x", "xla_default_over_chosen.reverse-mode gradient, 1 s.warm_cpu_s", lambda v: f"{v:.2f}"),
        ("A batch of 64 gains least (1.27x)", "xla_default_over_chosen.sweep, 64 x 1 s.warm_cpu_s", lambda v: f"{v:.2f}"),
        ("mostly batched matrix work, 2.47x", "xla_default_over_chosen.adjoint gradient, 1 s.warm_cpu_s",
         lambda v: f"{v:.2f}"),
    ]
]


# docs/benchmarks.md, "Every peer in one run": the current run and its repeat
_R = "table.{}.ratios."
_SW = "table.{}.rows.ehsjax sweep (64 configurations, per configuration)."
_SIM = "table.{}.rows.ehsjax simulate (one configuration)."
_PEER = "table.{}.rows." + PEER + "."
_MS = "table.{}.rows.matched accuracy: ehsjax sweep, Dopri8 at the loosest rtol within 1e-08 m (64 configurations, per configuration)."
_F2 = lambda v: f"{v:.2f}"  # noqa: E731
QUOTES += [
    ("docs/benchmarks.md", text, kept, key.format(i), fmt) for text, kept, key, fmt, horizons in [
        ("as it runs one configuration). Load average 0.6 at the start.", CLC,
         "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}", (None,)),
        ("sweep costs 1.72x (1 s) and 1.58x (2 s) more per configuration", CLC,
         _R + "sweep_with_diffrax_dopri8_over_default_per_config_cpu", _F2, (0, 1)),
        ("`simulate` 0.83x (1 s) and 0.81x (2 s)", CLC, _R + "simulate_with_diffrax_dopri8_over_default_cpu", _F2, (0, 1)),
        ("Batched, ehsjax is 99x (1 s) and 72x (2 s) cheaper", CLC, _R + "scipy_over_batched_per_config_cpu",
         lambda v: f"{v:.0f}", (0, 1)),
        ("throughput is 1.53x (1 s) and 1.58x (2 s) the compiled peer's", CLC,
         _R + "batched_throughput_per_machine_over_compiled_one_process_per_core", _F2, (0, 1)),
        ("process per core (0.0319 against 0.0487 CPU s per configuration over 1 s", CLC, _SW + "cpu_s",
         lambda v: f"{v:.4f}", (0,)),
        ("process per core (0.0319 against 0.0487 CPU s per configuration over 1 s", CLC, _PEER + "cpu_s",
         lambda v: f"{v:.4f}", (0,)),
        ("One `simulate` costs 1.42x (1 s) and 1.00x (2 s) the compiled peer's solve", CLC,
         _R + "single_over_compiled_cpu", _F2, (0, 1)),
        ("(0.069 against 0.0487 CPU s over 1 s, 7 408 steps)", CLC, _SIM + "cpu_s", lambda v: f"{v:.3f}", (0,)),
        ("(0.069 against 0.0487 CPU s over 1 s, 7 408 steps)", CLC, _SIM + "steps",
         lambda v: f"{v:,.0f}".replace(",", " "), (0,)),
        ("Reverse mode costs 5.93x (1 s) and 6.51x (2 s) a forward run", CLC, _R + "reverse_gradient_over_forward_cpu",
         _F2, (0, 1)),
        ("finite differences cost 1.50x and 1.67x as much", CLC,
         _R + "compiled_fd_gradient_over_ehsjax_reverse_gradient_cpu", _F2, (0, 1)),
        ("The continuous adjoint costs 4.49x (1 s) and\n  3.98x (2 s) a forward run", CLC,
         _R + "adjoint_gradient_over_forward_cpu", _F2, (0, 1)),
        ("the peer's finite differences 1.98x and 2.73x as", CLC,
         _R + "compiled_fd_gradient_over_ehsjax_adjoint_gradient_cpu", _F2, (0, 1)),
        ("vmapped over 4 starts 1.55x and 2.45x as much per", CLC,
         _R + "compiled_fd_gradient_over_ehsjax_batched_adjoint_gradient_per_start_cpu", _F2, (0, 1)),
        ("Forward mode costs 10.56x and 9.27x.", CLC, _R + "forward_mode_gradient_over_forward_cpu", _F2, (0, 1)),
        ("answered rtol\n  1e-7 (at 1e-6 the worst checked configuration was 2.5e-08 m off)", CLC,
         _MS + "worst_error_of_the_checked_by_rtol_m.1e-06", lambda v: f"{v:.1e}", (0,)),
        ("answered rtol\n  1e-7 (at 1e-6", CLC, _MS + "rtol", lambda v: f"{v:.0e}".replace("e-0", "e-"), (0,)),
        ("4 812 steps\n  per configuration over 1 s, median, instead of 7 465 at the default", CLC,
         _MS + "steps_per_config_median", lambda v: f"{v:,.0f}".replace(",", " "), (0,)),
        ("4 812 steps\n  per configuration over 1 s, median, instead of 7 465 at the default", CLC,
         _SW + "steps_per_config_median", lambda v: f"{v:,.0f}".replace(",", " "), (0,)),
        ("machine is then 2.53x the compiled peer's over 1 s and 2.28x over 2 s", CLC,
         _R + "matched_accuracy_batched_throughput_per_machine_over_compiled_one_process_per_core", _F2, (0, 1)),
        ("[`closed_loop_cost_repeat.json`](closed_loop_cost_repeat.json) (load average\n  1.3 at its start)", CLC_REP,
         "machine.load_average_1_5_15_min_at_start.0", lambda v: f"{v:.1f}", (None,)),
        ("the compiled peer took 0.0449 CPU s over 1 s, the sweep", CLC_REP, _PEER + "cpu_s", lambda v: f"{v:.4f}",
         (0,)),
        ("  0.0407 per configuration; the batch's throughput was 1.11x (1 s) and", CLC_REP, _SW + "cpu_s",
         lambda v: f"{v:.4f}", (0,)),
        ("the batch's throughput was 1.11x (1 s) and\n  1.62x (2 s) the compiled peer's", CLC_REP,
         _R + "batched_throughput_per_machine_over_compiled_one_process_per_core", _F2, (0, 1)),
        ("90x and 134x scipy's", CLC_REP, _R + "scipy_over_batched_per_config_cpu", lambda v: f"{v:.0f}", (0, 1)),
        ("one `simulate` 1.77x and\n  1.66x the compiled peer", CLC_REP, _R + "single_over_compiled_cpu", _F2, (0, 1)),
        ("finite differences 1.01x and 1.78x\n  reverse mode", CLC_REP,
         _R + "compiled_fd_gradient_over_ehsjax_reverse_gradient_cpu", _F2, (0, 1)),
    ] for i in horizons
]
# the earlier pairs of runs, each sentence quoting both runs of its pair over both horizons
_BS, _BLOG = (CLC_BS, CLC_BS_REP), (CLC_BLOG, CLC_BLOG_REP)
QUOTES += [
    ("docs/benchmarks.md", text, kept, _R.format(i) + key, fmt) for text, pair, key, fmt in [
        ("  there the batch's throughput per machine was 1.28x / 1.54x and 1.08x / 1.06x", _BS,
         "batched_throughput_per_machine_over_compiled_one_process_per_core", _F2),
        ("  the compiled peer's (1 s / 2 s), and 60x / 103x and 63x / 43x scipy's.", _BS,
         "scipy_over_batched_per_config_cpu", lambda v: f"{v:.0f}"),
        ("  there the batch's throughput per machine was 1.49x / 1.08x and 1.00x / 1.45x", _BLOG,
         "batched_throughput_per_machine_over_compiled_one_process_per_core", _F2),
        ("  the compiled peer's (1 s / 2 s), 97x / 75x and 47x / 83x scipy's, and the adjoint", _BLOG,
         "scipy_over_batched_per_config_cpu", lambda v: f"{v:.0f}"),
        ("  4.17x / 3.92x and 5.85x / 3.23x a forward run.", _BLOG, "adjoint_gradient_over_forward_cpu", _F2),
    ] for kept in pair for i in (0, 1)
]


# docs/benchmarks.md, "The loop's continuous adjoint", the current run (docs/adjoint_gradient.json)
_ADJ_NOW_ROWS = [
    ('| the cost alone (forward) | 0.0285 (0.0284) | 1 | | 0.164 (0.137) | 1 | |', 'forward', ('cpu_s', 'wall_s')),
    ('| reverse mode through the solver | 0.140 (0.140) | 4.91 | 1.3e-05 | 0.727 (0.726) | 4.42 | 7.3e-05 |', 'reverse', ('cpu_s', 'wall_s', 'over_forward_cpu', 'max_diff_vs_central_differences_relative_to_largest')),
    ('| `ExponentialAdjoint()` (dt 2.5e-4 s) | 0.108 (0.0806) | 3.77 | 9.6e-05 | 0.552 (0.442) | 3.36 | 1.5e-04 |', 'adjoint, dt 250 us', ('cpu_s', 'wall_s', 'over_forward_cpu', 'max_diff_vs_central_differences_relative_to_largest')),
    ('| `ExponentialAdjoint(1.25e-4)` | 0.189 (0.134) | 6.64 | 1.8e-05 | 0.739 (0.534) | 4.50 | 7.8e-05 |', 'adjoint, dt 125 us', ('cpu_s', 'wall_s', 'over_forward_cpu', 'max_diff_vs_central_differences_relative_to_largest')),
    ('| `ExponentialAdjoint(block=10**9)` (one block) | 0.174 (0.127) | 6.09 | 9.6e-05 | 0.659 (0.497) | 4.01 | 1.5e-04 |', 'adjoint, dt 250 us, one block', ('cpu_s', 'wall_s', 'over_forward_cpu', 'max_diff_vs_central_differences_relative_to_largest')),
    ('| reverse mode, 16 starts vmapped, per start | 0.133 | | | 0.594 | | |', 'reverse, 16 starts', ('cpu_s_per_start',)),
    ('| `ExponentialAdjoint()`, 16 starts vmapped, per start | 0.126 | | | 0.538 | | |', 'adjoint, dt 250 us, 16 starts', ('cpu_s_per_start',)),
    ('| compiled peer: one-sided finite differences (8 LSODA solves) | 0.278 | | | 1.19 | | |', 'compiled peer: one-sided finite-difference gradient in 7 gains (8 LSODA solves)', ('cpu_s',)),
]
_AN = "horizons.{} s.rows."
_AN1, _ANR, _AN16 = _AN + "adjoint, dt 250 us.", _AN + "reverse.", _AN + "adjoint, dt 250 us, 16 starts."
_ANFD = _AN + _FD + "."
QUOTES += [
    ("docs/benchmarks.md", row, ADJ_NOW, _AH.format(h, name) + key, _ADJ_FMT.get(key, _cpu_wall))
    for row, name, keys in _ADJ_NOW_ROWS for h in (1, 2) for key in keys
] + [
    ("docs/benchmarks.md", text, ADJ_NOW, key.format(h), fmt) for text, key, fmt, hs in [
        ("[`adjoint_gradient.json`](adjoint_gradient.json) (load average 0.3 at", "machine.load_average_1_5_15_min_at_start.0",
         lambda v: f"{v:.1f}", (None,)),
        ("the adjoint costs 3.77x (1 s) and 3.36x (2 s) a forward", _AN1 + "over_forward_cpu", _F2, (1, 2)),
        ("run, reverse mode 4.91x and 4.42x", _ANR + "over_forward_cpu", _F2, (1, 2)),
    ] for h in hs
] + [
    ("docs/benchmarks.md", text, ADJ_NOW, (a.format(h), b.format(h)), fmt) for text, a, b, fmt, hs in [
        ("the adjoint is 1.30x and 1.32x cheaper", _ANR + "cpu_s", _AN1 + "cpu_s", _F2, (1, 2)),
        ("finite differences on one core cost 2.59x (1 s) and 2.16x", _ANFD + "cpu_s", _AN1 + "cpu_s", _F2, (1, 2)),
        ("1.99x and 1.64x as much as reverse mode", _ANFD + "cpu_s", _ANR + "cpu_s", _F2, (1, 2)),
        ("2.21x and 2.22x as much as the adjoint per start", _ANFD + "cpu_s", _AN16 + "cpu_s_per_start", _F2, (1, 2)),
        ("took 4.3x as long over 2 s as over\n1 s", _ANFD.format(2) + "cpu_s", _ANFD.format(1) + "cpu_s",
         lambda v: f"{v:.1f}", (None,)),
    ] for h in hs
] + [
    ("docs/benchmarks.md", "5.1 s for the adjoint against 7.5 s for\n  reverse mode", ADJ_NOW, _AH.format(1, name) + "first_call_s",
     lambda v: f"{v:.1f}") for name in ("adjoint, dt 250 us", "reverse")
]

H2H, H2H_BEFORE, H2H_SINE = "docs/head_to_head.json", "docs/head_to_head_before.json", "docs/head_to_head_sine_only.json"
H2H_PADDED, H2H_REPEAT = "docs/head_to_head_padded.json", "docs/head_to_head_repeat.json"
H2H_BL, H2H_BL_REPEAT = "docs/head_to_head_before_log.json", "docs/head_to_head_before_log_repeat.json"
_HW, _HC = "horizons.{}.peer_over_sweep_wall.{}", "horizons.{}.peer_over_sweep_cpu.median"


def _exp1(v):
    return f"{v:.1e}".replace("e-0", "e-")


def _spaced(v):
    return f"{v:,.0f}".replace(",", " ")


_H2H_ROWS = [
    (H2H_BEFORE, "| before ([`head_to_head_before.json`](head_to_head_before.json)) | 5 | 1.28 (1.24-1.32) | 1.19 "
                 "(1.19-1.21) | 0.0154 / 0.0199 |"),
    (H2H_SINE, "| the reference's sine as arithmetic ([`head_to_head_sine_only.json`](head_to_head_sine_only.json)) | 5 "
               "| 1.44 (1.08-1.76) | 1.32 (1.24-1.37) | 0.0181 / 0.0294 |"),
    (H2H_PADDED, "| and the stages padded to 16 ([`head_to_head_padded.json`](head_to_head_padded.json)) | 7 | 1.54 "
                 "(1.45-1.79) | 1.41 (1.07-1.54) | 0.0207 / 0.0311 |"),
    (H2H_BL, "| before the logarithm, at `68df66b` ([`head_to_head_before_log.json`](head_to_head_before_log.json)) "
             "| 7 | 1.60 (1.42-1.84) | 1.45 (1.22-1.52) | 0.0173 / 0.0313 |"),
    (H2H, "| and the odd powers' logarithm vectorised (the package now, [`head_to_head.json`](head_to_head.json)) | 7 "
          "| 1.49 (1.25-1.68) | 1.62 (1.41-1.71) | 0.0177 / 0.0251 |"),
    (H2H_REPEAT, "| the package now, again ([`head_to_head_repeat.json`](head_to_head_repeat.json)) | 7 | 1.58 "
                 "(1.54-1.70) | 1.48 (1.35-2.11) | 0.0226 / 0.0359 |"),
    (H2H_BL_REPEAT, "| before the logarithm, again ([`head_to_head_before_log_repeat.json`]"
                    "(head_to_head_before_log_repeat.json)) | 7 | 1.49 (1.48-1.59) | 1.48 (1.36-1.65) | 0.0232 / 0.0346 |"),
]
QUOTES += [("docs/benchmarks.md", row, kept, _HW.format(h, stat), lambda v: f"{v:.2f}")
           for kept, row in _H2H_ROWS for h in (0, 1) for stat in ("median", "min", "max")]
QUOTES += [("docs/benchmarks.md", row, kept, f"horizons.0.per_config_wall_s.{who}", lambda v: f"{v:.3g}")
           for kept, row in _H2H_ROWS for who in ("sweep", "peer")]
QUOTES += [("docs/benchmarks.md", row, kept, "settings.rounds", str) for kept, row in _H2H_ROWS]
QUOTES += [("docs/benchmarks.md", text, kept, key, fmt) for text, kept, key, fmt in [
    ("configuration: they agree within 2.7e-9 m (median 6.7e-10 m over 1 s), every run", H2H,
     "horizons.0.agreement.max_abs_e_peer_minus_e_ehsjax_m", _exp1),
    ("configuration: they agree within 2.7e-9 m (median 6.7e-10 m over 1 s), every run", H2H,
     "horizons.0.agreement.median_m", _exp1),
    ("configuration over 1 s in the first, 0.0294 and 0.0311 in the others); the", H2H_SINE,
     "horizons.0.per_config_wall_s.peer", lambda v: f"{v:.3g}"),
    ("configuration over 1 s in the first, 0.0294 and 0.0311 in the others); the", H2H_PADDED,
     "horizons.0.per_config_wall_s.peer", lambda v: f"{v:.3g}"),
    ("- The machine was slower in the second and third runs (the peer 0.0199 wall s per", H2H_BEFORE,
     "horizons.0.per_config_wall_s.peer", lambda v: f"{v:.3g}"),
    ("within 7 %; in the second and third, single rounds strayed (1.08 and 1.07), which the", H2H_SINE,
     _HW.format(0, "min"), lambda v: f"{v:.2f}"),
    ("within 7 %; in the second and third, single rounds strayed (1.08 and 1.07), which the", H2H_PADDED,
     _HW.format(1, "min"), lambda v: f"{v:.2f}"),
    ("  package gave 1.60 and 1.49 over 1 s. Pooled over both runs of each (14 rounds),", H2H_BL,
     _HW.format(0, "median"), lambda v: f"{v:.2f}"),
    ("  package gave 1.60 and 1.49 over 1 s. Pooled over both runs of each (14 rounds),", H2H_BL_REPEAT,
     _HW.format(0, "median"), lambda v: f"{v:.2f}"),
    ("  over 2 s (1.28x and 1.19x in the first run).", H2H_BEFORE, _HW.format(0, "median"), lambda v: f"{v:.2f}"),
    ("  over 2 s (1.28x and 1.19x in the first run).", H2H_BEFORE, _HW.format(1, "median"), lambda v: f"{v:.2f}"),
    ("machine's load. The first three are from a working tree on commit\n`9b04a3e`", H2H_PADDED, "machine.git_head",
     lambda v: v[:7]),
    ("machine's load. The first three are from a working tree on commit\n`9b04a3e`", H2H_BEFORE, "machine.git_head",
     lambda v: v[:7]),
    ("machine's load. The first three are from a working tree on commit\n`9b04a3e`", H2H_SINE, "machine.git_head",
     lambda v: v[:7]),
    ("last four from one later session, of commit `68df66b`", H2H_BL, "machine.git_head", lambda v: v[:7]),
    ("last four from one later session, of commit `68df66b`", H2H_BL_REPEAT, "machine.git_head", lambda v: v[:7]),
    ("configuration 7 464 to 7 471 over 1 s, median).", H2H_SINE, "horizons.0.sweep_steps_median", _spaced),
    ("configuration 7 464 to 7 471 over 1 s, median).", H2H_PADDED, "horizons.0.sweep_steps_median", _spaced),
    ("steps per configuration 7 465 against 7 471 over 1 s, median).", H2H, "horizons.0.sweep_steps_median", _spaced),
    ("steps per configuration 7 465 against 7 471 over 1 s, median).", H2H_BL, "horizons.0.sweep_steps_median",
     _spaced),
]]


def _pooled_ratio(files, horizon, kind):
    rounds = [r for f in files for r in json.loads((ROOT / f).read_text())["horizons"][horizon]["rounds"]]
    return float(statistics.median([r[f"peer_{kind}_s"] / r[f"sweep_{kind}_s"] for r in rounds]))


@pytest.mark.parametrize("files, horizon, kind, text", [
    ((H2H_BL, H2H_BL_REPEAT), 0, "wall", "the median ratio over 1 s is 1.52 before the logarithm"),
    ((H2H, H2H_REPEAT), 0, "wall", "the median ratio over 1 s is 1.52 before the logarithm and 1.58 now"),
    ((H2H_BL, H2H_BL_REPEAT), 1, "wall", "1.47 before and 1.61 now (CPU"),
    ((H2H, H2H_REPEAT), 1, "wall", "1.47 before and 1.61 now (CPU"),
    ((H2H_BL, H2H_BL_REPEAT), 1, "cpu", "(CPU seconds: 1.46 and 1.56 over 2 s)"),
    ((H2H, H2H_REPEAT), 1, "cpu", "(CPU seconds: 1.46 and 1.56 over 2 s)"),
])
def test_pooled_head_to_head_ratios_are_the_files(files, horizon, kind, text):
    doc = (ROOT / "docs/benchmarks.md").read_text()
    assert text in " ".join(doc.split()), text
    assert f"{_pooled_ratio(files, horizon, kind):.2f}" in text


def _value(kept: str, key):
    if isinstance(key, tuple):  # a ratio the document states: (numerator key, denominator key)
        return _value(kept, key[0]) / _value(kept, key[1])
    path = ROOT / kept
    if key.startswith("output:"):  # a regex over a notebook's stored cell outputs
        nb = json.loads(path.read_text(encoding="utf-8"))
        text = "\n".join("".join(o.get("text", "")) for c in nb["cells"] if c["cell_type"] == "code"
                         for o in c.get("outputs", []))
        m = re.search(key[len("output:"):], text)
        assert m, f"{kept}: no stored output matches {key!r}"
        return m.group(1)
    doc = json.loads(path.read_text(encoding="utf-8"))
    for part in key.split("."):
        if isinstance(doc, list) and part.isdigit() and int(part) < len(doc):
            doc = doc[int(part)]
            continue
        assert isinstance(doc, dict) and part in doc, f"{kept}: no key {key!r} (at {part!r})"
        doc = doc[part]
    return doc


def _number_in(text: str, number: str) -> bool:
    return re.search(rf"(?<![0-9.]){re.escape(number)}(?![0-9])", text) is not None


@pytest.mark.parametrize("doc, quoted, kept, key, fmt", QUOTES, ids=[f"{q[0]}:{q[3]}" for q in QUOTES])
def test_each_quoted_number_equals_its_kept_file(doc, quoted, kept, key, fmt):
    text = (ROOT / doc).read_text(encoding="utf-8")
    if quoted.endswith("_S"):  # a number the document states next to its file's name
        assert Path(kept).name in text, f"{doc} does not name {kept}"
        window = text[max(0, text.index(Path(kept).name) - 300):text.index(Path(kept).name) + 300]
        want = fmt(_value(kept, key))
        assert _number_in(window, want), f"{doc}: near {kept} no {want!r} ({key})"
        return
    assert quoted in text, f"{doc} no longer quotes {quoted!r}: update this table with the text"
    want = fmt(_value(kept, key))
    assert _number_in(quoted.replace("\n", " "), want), f"{doc} quotes {quoted!r}; {kept} {key} gives {want}"


def test_every_kept_file_named_here_exists():
    for _, _, kept, _, _ in QUOTES:
        assert (ROOT / kept).exists(), kept


def test_the_every_peer_table_is_its_kept_files_rendering():
    out = subprocess.run([sys.executable, "benchmarks/closed_loop_cost.py", "--render", CLC], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    text = (ROOT / "docs/benchmarks.md").read_text(encoding="utf-8")
    missing = [line for line in out.stdout.splitlines() if line.strip() and line not in text]
    assert not missing, f"docs/benchmarks.md lacks these lines of {CLC}'s table: {missing}"
