"""The one flag grammar of every command: `--out` names the main output (its format from
the extension), defaults and units in `--help`, `--quiet`, and old flags that keep
working for one release with a deprecation message."""

from __future__ import annotations

import argparse
import sys

from .. import _progress


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's defaults formatter, without `(default: None)` or a default the help already states."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "default" in text:
            return text
        return super()._get_help_string(action)


def deprecated(new: str, old: str):
    """An argparse action for the old flag `old`: stores into the new flag's destination and
    says once on stderr that `old` is deprecated in favour of `new`."""

    class _Deprecated(argparse.Action):
        def __call__(self, parser, namespace, values, option_string=None):
            print(f"ehsjax: {old} is deprecated and will be removed in the next release; use {new}",
                  file=sys.stderr)
            setattr(namespace, self.dest, values)

    return _Deprecated


def add_quiet(p) -> None:
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bars or progress messages")


def apply_quiet(args) -> None:
    _progress.set_quiet(bool(getattr(args, "quiet", False)))


def progress_message(quiet: bool, text: str) -> None:
    """A progress line on stderr (not with --quiet)."""
    if not quiet:
        print(text, file=sys.stderr, flush=True)
