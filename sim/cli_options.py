"""What every ``slopewatch`` command shares: its options and the one error translator.

It lives in ``sim`` (the lowest package) because the commands of all three packages use it;
it imports only click, so ``--help`` stays instant.

Conventions, once for all commands:

* ``--out`` names where a command writes: a folder for the commands that write several files
  (``demo``, ``replay``, ``validate``, ``srm``, ``sweep``, ``log export``), the log file for
  ``sim run``. (``--plots`` and ``--report`` are its old spellings, still accepted.)
* ``--json`` prints one JSON object on stdout for commands that end with a result (``replay``,
  ``validate``, ``srm``, ``log info``); for the streaming ``monitor`` it prints JSON lines, one
  object per event.
* ``--workers`` defaults to the number of cores wherever runs are batched (``validate``,
  ``srm``, ``sweep``); ``--workers 1`` runs inline.
* Library errors become one ``Error: <file or parameter>: <what>`` line (exit status 1);
  warnings (e.g. a log cut off by a crash) one ``warning: ...`` line each on stderr.
"""

from __future__ import annotations

import contextlib
import sys
import warnings
from pathlib import Path
from typing import Iterator

import click

__all__ = ["cli_errors", "error_message", "json_option", "out_option", "runs_dir_option",
           "scheduler_option", "workers_option"]


def error_message(exc: BaseException) -> str:
    """The one-line message of a library error (an OS error names its file)."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


@contextlib.contextmanager
def cli_errors(*errors: type[BaseException]) -> Iterator[None]:
    """Run a command body: library errors -> one-line :class:`click.ClickException`.

    ``ValueError`` (every slopewatch input error is one), ``OSError``, ``RuntimeError`` and
    ``errors`` are translated; warnings are printed as one stderr line each; a closed stdout
    (``| head``) ends the command quietly.
    """
    def show(message, category, filename, lineno, file=None, line=None):
        click.echo(f"warning: {message}", err=True)

    with warnings.catch_warnings():
        warnings.simplefilter("always", UserWarning)
        warnings.showwarning = show
        try:
            yield
        except click.ClickException:
            raise
        except BrokenPipeError:  # pragma: no cover - e.g. `| head`
            sys.exit(0)
        except (ValueError, OSError, RuntimeError, *errors) as exc:
            raise click.ClickException(error_message(exc)) from None


def out_option(help: str, *old_names: str, required: bool = False, default: Path | None = None):
    """``--out FOLDER`` (see the module docstring); ``old_names`` are accepted too."""
    return click.option("--out", *old_names, "out", type=click.Path(file_okay=False, path_type=Path),
                        default=default, required=required, show_default=default is not None, help=help)


json_option = click.option("--json", "as_json", is_flag=True, help="Print the result as one JSON object.")

workers_option = click.option("--workers", type=click.IntRange(min=1), default=None,
                              help="Local worker processes for the runs (default: the number of cores; "
                                   "1 runs them in this process).")

scheduler_option = click.option("--scheduler", default=None, metavar="ADDRESS",
                                help="Dask scheduler (tcp://HOST:8786) to run on instead of local workers.")

runs_dir_option = click.option("--runs-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
                               help="Run-log cache (default $SLOPEWATCH_CACHE/runs or ~/.cache/slopewatch/runs).")
