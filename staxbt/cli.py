"""What every ``python -m staxbt.<tool>`` shares: the --config option and one-line errors.

Bad input (a config, scene or tree file, an argument) ends a command with exit status 2 and a
single ``error: ...`` line naming the file and the problem, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import faulthandler
import io
import signal
import sys
from collections.abc import Callable
from pathlib import Path

from staxbt.config import DEFAULT, Config, ConfigError
from staxbt.memory import keep_freed_memory
from staxbt.world.generate import GenerationError
from staxbt.world.scene import SceneError

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class CliError(ValueError):
    """A command-line argument is unusable."""


BAD_INPUT_ERRORS: tuple[type[Exception], ...] = (CliError, ConfigError, SceneError,
                                                 GenerationError)


MAX_OBJECTS = 60  # the most objects a generated shelf may be asked for


def check_objects(n: int) -> int:
    """``n`` as an --objects value, or a CliError saying why not."""
    if not 1 <= n <= MAX_OBJECTS:
        raise CliError(f"--objects must lie in 1..{MAX_OBJECTS}, got {n}")
    return n


def register_bad_input(*errors: type[Exception]) -> None:
    """Let higher layers (tree loading, ...) declare their errors as bad input."""
    global BAD_INPUT_ERRORS
    BAD_INPUT_ERRORS = (*BAD_INPUT_ERRORS, *errors)


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, default=None,
                        help="TOML file overriding the defaults of staxbt.config")


def load_config(path: Path | None) -> Config:
    return DEFAULT if path is None else Config.load(path)


def _stacks_on_sigusr1() -> None:
    """``kill -USR1 PID`` prints every thread's stack on stderr: where a command that seems
    hung waits."""
    if not hasattr(signal, "SIGUSR1"):
        return
    # No file descriptor behind stderr (a caller's captured stream): nothing to register.
    with contextlib.suppress(AttributeError, ValueError, io.UnsupportedOperation):
        faulthandler.register(signal.SIGUSR1, file=sys.stderr, all_threads=True)


def run_cli(body: Callable[[], int]) -> int:
    """Run a command body, turning bad input into one line and exit status 2."""
    keep_freed_memory()  # before the first frame: every command may perceive
    _stacks_on_sigusr1()
    try:
        return body()
    except BAD_INPUT_ERRORS as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
