"""The sweeps' process pool (core.pool): a worker that dies mid-task is reported, not a traceback."""
import os

import pytest

from core.cli import main
from core.errors import WorkerLostError
from core.pool import run_tasks


def test_a_worker_that_dies_is_reported_with_what_had_finished():
    """os._exit in a worker ends it as a kill would (no exception reaches the pool)."""
    with pytest.raises(WorkerLostError, match="stopped abruptly"):
        run_tasks(os._exit, [7], jobs=2)


def test_the_command_line_says_so_and_exits_3(monkeypatch, capsys, tmp_path):
    """The registered `reproduce` command replaced by one whose pool lost a worker (the parser takes the
    command from the registry, so the registry's entry is the one replaced; --cases names no real case, so
    nothing would run if the replacement did not take)."""
    import attrs

    from core.registry import default_registry

    def lost(args):
        raise WorkerLostError("a worker process stopped abruptly")
    commands = default_registry().commands
    monkeypatch.setitem(commands, "reproduce", attrs.evolve(commands["reproduce"], run=lost))
    assert main(["reproduce", "-o", str(tmp_path), "--cases", "none"]) == 3
    err = capsys.readouterr().err
    assert err.startswith("error: a worker process stopped abruptly") and "Traceback" not in err
