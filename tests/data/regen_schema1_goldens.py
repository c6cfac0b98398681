"""Golden report outputs of ``tests/data/schema1.sqlite`` (checked by ``tests/test_storage_v2.py``).

The goldens were written by the schema-1 code reading the schema-1 fixture; the migration
test checks that today's code prints exactly the same for the migrated database. After a
deliberate change of a report's format, regenerate them with the current code::

    PYTHONPATH=$PWD python tests/data/regen_schema1_goldens.py

(a read-only ``report`` never modifies the fixture: the current code reads a migrated
temporary copy of it). Best, write them with code that still reads schema 1 as it is, so
that the test keeps comparing against reports that involve no migration::

    PYTHONPATH=<schema-1 checkout> python tests/data/regen_schema1_goldens.py --out tests/data/schema1_reports
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

DATA = Path(__file__).resolve().parent
FIXTURE = DATA / "schema1.sqlite"
GOLDEN = DATA / "schema1_reports"

_LEARNING = ("success", "performance", "action-norm")
_FORMATS = {"terminal": "txt", "markdown": "md", "csv": "csv", "latex": "tex"}

#: golden file name -> ``taskexp report`` arguments (without ``--db``)
REPORTS: dict[str, list[str]] = {
    **{f"entropy.{ext}": ["--table", "entropy", "--format", fmt] for fmt, ext in _FORMATS.items()},
    **{f"{table}.{ext}": ["--table", table, "--env", "planar-reach", "--format", fmt]
       for table in _LEARNING for fmt, ext in _FORMATS.items()},
    "entropy-planar-reach.csv": ["--table", "entropy", "--env", "planar-reach", "--format", "csv"],
    "success-deterministic.md": ["--table", "success", "--env", "planar-reach", "--eval", "deterministic",
                                 "--format", "markdown"],
    "performance-thesis.md": ["--table", "performance", "--env", "planar-reach", "--compare", "thesis",
                              "--format", "markdown"],
}


def render_report(db: str | Path, argv: list[str]) -> str:
    """Standard output of ``taskexp report <argv> --db <db>``, run in this process."""
    from taskexp.cli.main import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        try:
            main(["report", *argv, "--db", str(db)])
        except SystemExit as exc:
            if exc.code not in (0, None):
                raise RuntimeError(f"taskexp report {' '.join(argv)} exited {exc.code}") from None
    return out.getvalue()


def regenerate(db: str | Path = FIXTURE, out: Path = GOLDEN) -> None:
    out.mkdir(exist_ok=True)
    for name, argv in REPORTS.items():
        (out / name).write_text(render_report(db, argv))


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=GOLDEN, help="folder for the golden files")
    out = parser.parse_args().out
    regenerate(out=out)
    print(f"wrote {len(REPORTS)} golden reports to {out}")
