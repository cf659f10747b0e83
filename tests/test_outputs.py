"""Outputs stay inside their folder, are written atomically and completely or not at all, and
every command-line failure is one line on stderr with exit status 2 (bad input) or 1 (run)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from encircle import atomic, cli
from encircle.exceptions import OutputError
from encircle.visual import plotting

SHORT = ["--duration", "1"]


def one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    """The error line, which ends stderr (a progress bar may come before it)."""
    err = capsys.readouterr().err
    assert err.endswith("\n") and "Traceback" not in err, err
    line = err[:-1].rsplit("\n", 1)[-1]
    assert line.startswith("encircle: "), err
    return line


@pytest.mark.parametrize("name", ["../../escaped", "/tmp/absolute", "a/b", "x y"])
def test_scenario_name_cannot_leave_the_output_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    scenario = tmp_path / "in" / "evil.toml"
    scenario.parent.mkdir()
    scenario.write_text(f"name = {json.dumps(name)}\n[random_annulus]\n")
    out = tmp_path / "deep" / "er" / "out"
    assert cli.main(["run", str(scenario), "--out", str(out), "--gif", *SHORT]) == 2
    assert "`name`" in one_line_error(capsys)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["evil.toml", "in"]


def test_existing_output_is_refused_unless_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "paper-six", "--out", str(tmp_path), *SHORT]
    assert cli.main(argv) == 0
    folder = tmp_path / "paper-six"
    (folder / "stale.txt").write_text("from an older run")
    capsys.readouterr()
    assert cli.main(argv) == 2
    assert "exists; pass --overwrite" in one_line_error(capsys)
    assert (folder / "stale.txt").exists()
    assert cli.main([*argv, "--overwrite"]) == 0
    assert not (folder / "stale.txt").exists() and (folder / "metrics.json").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["paper-six"], "no staging left behind"


def test_symlinks_are_not_written_through(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    (out / "paper-six").symlink_to(elsewhere)
    argv = ["run", "paper-six", "--out", str(out), *SHORT, "--overwrite"]
    assert cli.main(argv) == 2
    assert "symlink" in one_line_error(capsys)
    assert not list(elsewhere.iterdir())
    target = tmp_path / "target.txt"
    target.write_text("keep")
    link = tmp_path / "link.txt"
    link.symlink_to(target)
    with pytest.raises(OutputError, match="symlink"):
        atomic.write_text(link, "replaced")
    assert target.read_text() == "keep"


def test_interrupted_run_keeps_the_previous_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["reproduce", "--no-gif", "--out", str(tmp_path / "r"), "--overwrite"]
    monkeypatch.setattr(cli, "PAPER_SCENARIOS", ("paper-six", "paper-join"))
    assert cli.main(argv) == 0
    before = {p: p.read_bytes() for p in (tmp_path / "r").rglob("*") if p.is_file()}
    assert len(before) == 6

    def interrupt(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    # The second scenario's figure is interrupted: the first one's files are already written.
    calls = iter([plotting.plot_overview, interrupt])
    monkeypatch.setattr(plotting, "plot_overview", lambda *a, **k: next(calls)(*a, **k))
    capsys.readouterr()
    assert cli.main(argv) == 130
    assert "interrupted" in one_line_error(capsys)
    after = {p: p.read_bytes() for p in (tmp_path / "r").rglob("*") if p.is_file()}
    assert after == before
    assert [p.name for p in tmp_path.iterdir()] == ["r"], "no staging left behind"


def test_failed_write_leaves_no_partial_report(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from encircle.learning import evaluation

    def disk_full(records: object) -> object:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(evaluation, "records_to_json", disk_full)
    out = tmp_path / "eval"
    argv = ["eval", "--episodes", "2", "--max-time", "2", "--out", str(out)]
    assert cli.main(argv) == 1
    assert "No space left on device" in one_line_error(capsys)
    assert not list(tmp_path.iterdir()), "neither report.json nor a staging folder"


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--episodes", "0"),
        ("--episodes", "-5"),
        ("--batch", "0"),
        ("--batch", "-1"),
        ("--seed", "-1"),
        ("--n-pursuers", "0"),
        ("--episodes", "many"),
    ],
)
def test_eval_counts_are_usage_errors(
    capsys: pytest.CaptureFixture[str], option: str, value: str
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["eval", option, value])
    assert exit_info.value.code == 2
    assert option in capsys.readouterr().err


def test_bad_out_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a_file = tmp_path / "file"
    a_file.write_text("")
    assert cli.main(["run", "paper-six", "--out", str(tmp_path), *SHORT]) == 0
    (tmp_path / "paper-six").rename(tmp_path / "keep")
    (tmp_path / "paper-six").write_text("a file where the folder goes")
    capsys.readouterr()
    assert cli.main(["run", "paper-six", "--out", str(tmp_path), *SHORT, "--overwrite"]) == 2
    assert "not a folder" in one_line_error(capsys)
    # Under a regular file: bad input, refused before the run (issue 24, D13).
    assert cli.main(["run", "paper-six", "--out", str(a_file / "below"), *SHORT]) == 2
    assert "not a folder" in one_line_error(capsys)


def test_oversized_run_is_refused_by_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["run", "paper-six", "--duration", "1e12", "--out", str(tmp_path)]) == 2
    assert "would need" in one_line_error(capsys)
    assert not list(tmp_path.iterdir())


def test_mp4_without_ffmpeg_fails_before_the_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(cli.shutil, "which", lambda name: None)

    def no_run(*args: object, **kwargs: object) -> None:
        raise AssertionError("the run started")

    monkeypatch.setattr(cli, "run_scenario", no_run)
    assert cli.main(["run", "paper-six", "--out", str(tmp_path), "--mp4"]) == 2
    assert "ffmpeg" in one_line_error(capsys)
    assert not list(tmp_path.iterdir())


def test_scenario_errors_do_not_quote_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    secret = tmp_path / "secrets.env"
    secret.write_text("API_TOKEN=hunter2-value\nOTHER=x\n")
    out = tmp_path / "out"
    if Path("/proc/self/environ").exists():
        assert cli.main(["run", "/proc/self/environ", "--out", str(out)]) == 2
        err = one_line_error(capsys)
        assert os.environ["PATH"] not in err and "line 1, column" in err, err
    assert cli.main(["run", str(secret), "--out", str(out)]) == 2
    err = one_line_error(capsys)
    assert "hunter2" not in err and "line 1, column" in err, err


def test_unexpected_errors_are_one_line_too(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def bug(*args: object, **kwargs: object) -> None:
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(cli, "run_scenario", bug)
    assert cli.main(["run", "paper-six", "--out", str(tmp_path)]) == 1
    assert "internal error" in one_line_error(capsys)
    assert not list(tmp_path.iterdir())


def test_atomic_writes_keep_the_usual_permissions(tmp_path: Path) -> None:
    path = atomic.write_text(tmp_path / "a.txt", "x")
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]
