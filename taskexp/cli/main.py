"""The ``taskexp`` command: one module per command, joined here.

Errors of the user's making (:class:`TaskexpError`, usage errors) are printed as one
line on stderr with exit status 2; Ctrl-C exits with 130. SIGTERM is handled like Ctrl-C
(running jobs go back to pending, workers are stopped) and exits with 143.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import typer

from taskexp.cli import entropy, evaluate, export, jobs, plot, report, rerun, show, site, sweep, train
from taskexp.errors import ConfigError, TaskexpError

app = typer.Typer(
    name="taskexp",
    help="Task-space exploration in robot RL: entropy measurements, learning sweeps and reports.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(entropy.app, name="entropy")
app.add_typer(report.app, name="report")
app.add_typer(plot.app, name="plot")
app.add_typer(train.app, name="train")
app.add_typer(sweep.app, name="sweep")
app.add_typer(jobs.app, name="jobs")
app.add_typer(show.app, name="show")
app.add_typer(evaluate.app, name="evaluate")
app.add_typer(export.app, name="export")
app.add_typer(rerun.app, name="rerun")
app.add_typer(site.app, name="site")


INTERRUPTED = "interrupted; finished results are stored and the run can be resumed"


class Terminated(BaseException):
    """Raised in the main thread by SIGTERM (a BaseException, so every cleanup path that
    handles Ctrl-C runs for it too, and the CLI framework does not swallow it)."""


@contextmanager
def sigterm_as_exception() -> Iterator[None]:
    """While active, SIGTERM raises :class:`Terminated` in the main thread (once; repeats are ignored)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = False

    def handler(_signum, _frame) -> None:
        nonlocal received
        if not received:
            received = True
            raise Terminated()

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point."""
    try:
        with sigterm_as_exception():
            status = app(args=argv, prog_name="taskexp", standalone_mode=False)
    except Terminated:
        typer.echo(f"error: terminated (SIGTERM); {INTERRUPTED}", err=True)
        sys.exit(143)
    except typer.TyperException as exc:  # click usage errors (bad option, missing value, ...)
        if type(exc).__name__ == "NoArgsIsHelpError":  # a command group called without a command
            typer.echo(exc.format_message())
            sys.exit(0)
        message = " ".join(exc.format_message().split())
        typer.echo(f"error: {message}", err=True)
        sys.exit(2)
    except (typer.Abort, KeyboardInterrupt):
        typer.echo(f"error: {INTERRUPTED}", err=True)
        sys.exit(130)
    except TaskexpError as exc:
        message = exc.for_flag() if isinstance(exc, ConfigError) else str(exc)
        typer.echo(f"error: {' '.join(message.split())}", err=True)
        sys.exit(2)
    if status == 130:  # Ctrl-C inside a command (the CLI framework turns it into exit code 130)
        typer.echo(f"error: {INTERRUPTED}", err=True)
    sys.exit(status if isinstance(status, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()
