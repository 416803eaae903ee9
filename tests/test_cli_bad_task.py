"""A bad task spec given to any command that takes `--task`: one line naming the file, the key and what is valid,
exit 2, and nothing written (no output directory, no session, no device or arm opened)."""

from __future__ import annotations

from pathlib import Path

import pytest

from demotape.cli import main

GOOD = Path(__file__).parent / "data" / "tasks" / "green_box.toml"


@pytest.mark.parametrize(
    "command",
    [
        ["record", "--minutes", "0.1"],
        ["teleop"],
        ["deploy", "no-such-run/model.pt"],
        ["experiment"],
        ["quickstart"],
    ],
    ids=lambda c: c[0],
)
def test_a_bad_spec_is_one_line_and_nothing_is_written(
    command: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(GOOD.read_text().replace("standoff_m = 0.30", "standoff_m = 3.0"))
    out = tmp_path / "out"
    argv = [command[0], *(["--force-task"] if command[0] == "deploy" else []), *command[1:]]
    assert main([*argv, "--out", str(out), "--task", str(bad)]) == 2
    _, err = capsys.readouterr()
    (line,) = [x for x in err.splitlines() if x]
    assert line == f"demotape {command[0]}: error: {bad}: goal.standoff_m = 3.0: must be a number in [0.02, 1] m"
    assert not out.exists()
