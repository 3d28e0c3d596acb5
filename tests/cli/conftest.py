"""The bad-input contract every command shares: exit 2, one line on stderr, and no output left behind."""

from __future__ import annotations

import pytest

from strata.cli import main


@pytest.fixture
def run_bad(capsys):
    """``run_bad(argv, out=None)``: run a command that must fail; returns its one error line."""
    def run(argv: list[str], out=None) -> str:
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        if out is not None:
            assert not out.exists() and not list(out.parent.glob(f".{out.name}*"))
        return err[0]

    return run
