"""What the command-line tools share (``cdslm-gym`` and ``python -m agents.*``): help
texts without reStructuredText markup and with defaults shown, output paths checked
before any work, and one-line errors with exit code 2 instead of tracebacks."""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["HelpFormatter", "plain", "check_writable", "check_device", "guarded_main",
           "add_debug_flag"]

_ROLE = re.compile(r":[a-z]+:`(~?)([^`]+)`")


def plain(text: str) -> str:
    """``text`` without reStructuredText markup: ``` ``x`` ``` -> ``x``,
    ``:func:`~a.b.c``` -> ``c``, ``:mod:`a.b``` -> ``a.b``, ``::`` -> ``:``."""

    def role(m: re.Match) -> str:
        return m.group(2).rsplit(".", 1)[-1] if m.group(1) else m.group(2)

    text = _ROLE.sub(role, text)
    text = text.replace("``", "").replace("::\n", ":\n")
    return re.sub(r"\\\\\n", "\\\n", text)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Description and epilog as written (examples keep their lines); every option's help
    ends with its default where it has a meaningful one (not None, False or empty)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if ("%(default)" in text or default is None or default is False
                or default is argparse.SUPPRESS or default == [] or not action.option_strings):
            return text
        if isinstance(default, list | tuple):
            shown = " ".join(str(d) for d in default)
        else:
            shown = str(default)
        return f"{text} (default: {shown})" if text else f"(default: {shown})"


def check_writable(path, *, what: str, is_file: bool = False) -> Path:
    """Check, before any work is done, that the folder ``path`` (or the file ``path``) can
    be written: the folder (its parent for a file) exists and takes a file, or its nearest
    existing ancestor takes the folders (created for the probe and removed again, so that
    this also holds for root and odd file systems); a ValueError names
    ``what`` (e.g. ``--out``) and the path otherwise."""
    path = Path(path)
    folder = path.parent if is_file else path
    if is_file and path.is_dir():
        raise ValueError(f"{what} {str(path)!r} is a folder; give a file name")
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{what} {str(path)!r}: {str(folder)!r} exists and is not a folder")
    missing = []  # the folders to create for the probe, removed again after it
    probe = folder
    while not probe.exists():
        missing.append(probe)
        probe = probe.parent
    try:
        if not probe.is_dir():
            raise NotADirectoryError(f"{probe} is not a folder")
        for f in reversed(missing):
            f.mkdir()
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise ValueError(f"{what} {str(path)!r} is not writable: {exc.strerror or exc}") \
            from None
    finally:
        for f in missing:
            if f.is_dir():
                f.rmdir()
    return path


def check_device(device: str, *, what: str = "--device") -> str:
    """``device`` if torch can use it here: ``cpu``, ``auto``, ``cuda[:i]`` with that GPU
    present, ``mps`` where available; a ValueError naming ``what`` otherwise."""
    import torch

    if not isinstance(device, str):
        raise TypeError(f"{what} must be a str, got {type(device).__name__}")
    if device == "auto":
        return device
    try:
        dev = torch.device(device)
    except (RuntimeError, ValueError):
        raise ValueError(f"{what} {device!r} is not a torch device; use cpu, auto, cuda or "
                         "cuda:<index>") from None
    if dev.type == "cpu":
        return device
    if dev.type == "cuda":
        n = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if n == 0:
            raise ValueError(f"{what} {device!r}: no CUDA GPU here; use cpu or auto")
        if dev.index is not None and dev.index >= n:
            raise ValueError(f"{what} {device!r}: this machine has {n} CUDA GPU(s), "
                             f"cuda:0 to cuda:{n - 1}")
        return device
    if dev.type == "mps" and torch.backends.mps.is_available():
        return device
    raise ValueError(f"{what} {device!r} is not available here; use cpu or auto")


def add_debug_flag(ap: argparse.ArgumentParser) -> None:
    """``--debug``: show the traceback of an error instead of its one-line message."""
    ap.add_argument("--debug", action="store_true",
                    help="show the full traceback of an error instead of a one-line message")


def guarded_main(prog: str, body: Callable[[], int], *, debug: bool = False) -> int:
    """Run a command's ``body``; an error becomes one line ``prog: message`` on stderr and
    exit code 2 (``debug``: the traceback is raised instead). ValueError and TypeError are
    the project's messages about the input; anything else is named by its type."""
    try:
        return body()
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - a command line shows a message, not a traceback
        if debug:
            raise
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        if not isinstance(exc, ValueError | TypeError) or not msg:
            msg = f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__
        print(f"{prog}: error: {msg} (--debug shows the traceback)", file=sys.stderr)
        return 2


def debug_requested(argv) -> bool:
    """Whether ``--debug`` is among the arguments (before they are parsed)."""
    return "--debug" in (sys.argv[1:] if argv is None else list(argv)) or \
        bool(os.environ.get("CDSLM_GYM_DEBUG"))
