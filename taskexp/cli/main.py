"""The ``taskexp`` command: one module per command, joined here.

Errors of the user's making (:class:`TaskexpError`, usage errors) are printed as one
line on stderr with exit status 2; Ctrl-C exits with 130.
"""

from __future__ import annotations

import sys

import typer

from taskexp.cli import entropy, jobs, plot, report, show, sweep, train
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


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point."""
    try:
        status = app(args=argv, prog_name="taskexp", standalone_mode=False)
    except typer.TyperException as exc:  # click usage errors (bad option, missing value, ...)
        if type(exc).__name__ == "NoArgsIsHelpError":  # a command group called without a command
            typer.echo(exc.format_message())
            sys.exit(0)
        message = " ".join(exc.format_message().split())
        typer.echo(f"error: {message}", err=True)
        sys.exit(2)
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("error: interrupted; finished results are stored and the run can be resumed", err=True)
        sys.exit(130)
    except TaskexpError as exc:
        message = exc.for_flag() if isinstance(exc, ConfigError) else str(exc)
        typer.echo(f"error: {' '.join(message.split())}", err=True)
        sys.exit(2)
    if status == 130:  # Ctrl-C inside a command (the CLI framework turns it into exit code 130)
        typer.echo("error: interrupted; finished results are stored and the run can be resumed", err=True)
    sys.exit(status if isinstance(status, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()
