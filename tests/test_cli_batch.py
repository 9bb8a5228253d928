"""Tests of ``nicert batch`` (nicert.cli.batch_cmd)."""

from __future__ import annotations

import argparse
import csv
import io
from pathlib import Path

import pytest

from nicert import NICertificate
from nicert.batch import Progress, read_results
from nicert.cli import batch_cmd


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """Parse with the registered sub-command, as the ``nicert`` dispatcher does."""
    parser = argparse.ArgumentParser(prog="nicert")
    batch_cmd.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["batch", *argv])
    out, err = io.StringIO(), io.StringIO()
    code = batch_cmd.run(args, stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def test_mems_tolerance_summary_csv_and_certificates(tmp_path: Path) -> None:
    code, out, err = run_cli(["mems-tolerance:points=3", "--out", str(tmp_path / "r.jsonl"),
                              "--backend", "serial", "--csv", str(tmp_path / "r.csv"),
                              "--certificates", str(tmp_path / "certs"),
                              "--progress", "always"])
    assert code == 0
    assert "members: 9 (resumed 0, new 9)" in out
    assert "family k_h: sup = 0.895" in out and "every member" in out
    assert "ETA" in err and "/s" in err and "9/9" in err
    rows = read_results(tmp_path / "r.jsonl")
    assert len(rows) == 9
    with (tmp_path / "r.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 9
    for r in rows:
        cert = NICertificate.from_json((tmp_path / "certs" / f"{r.id}.json").read_text())
        assert cert.verify().passed
    from nicert.cli import main

    assert main(["verify", str(tmp_path / "certs" / f"{rows[0].id}.json")]) == 0


def test_blocking_members_give_exit_1_and_are_listed(tmp_path: Path) -> None:
    code, out, _ = run_cli(["non-ni:n=4,count=2,seed=0,reason=origin_pole",
                            "--out", str(tmp_path / "r.jsonl"), "--backend", "serial"])
    assert code == 1
    assert "blocking the family certificate: 2 member(s)" in out
    assert "not_ni" in out and "family k_h: none" in out


def test_existing_output_needs_resume(tmp_path: Path) -> None:
    argv = ["random:n=4,count=6,seed=1", "--out", str(tmp_path / "r.jsonl"), "--backend",
            "serial"]
    assert run_cli(argv)[0] == 0
    from nicert.errors import NicertError

    with pytest.raises(NicertError, match="resume"):
        run_cli(argv)
    code, out, _ = run_cli([*argv, "--resume"])
    assert code == 0 and "resumed 6, new 0" in out


def test_standalone_main_reports_errors_with_status_2(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture) -> None:
    code = batch_cmd.main(["random:count=3", "--out", str(tmp_path / "r.jsonl")])
    assert code == 2
    assert "option 'n' is required" in capsys.readouterr().err


def test_progress_line_rate_and_eta() -> None:
    buf = io.StringIO()
    bar = batch_cmd.ProgressLine(buf, tty=True)
    bar(Progress(done=25, total=100, resumed=0, elapsed_s=5.0,
                 counts={"ni": 24, "not_ni": 1, "inconclusive": 0}))
    text = buf.getvalue()
    assert text.startswith("\r[######") and "25/100" in text
    assert "5.0/s" in text and "ETA 15.0s" in text and "not_ni 1" in text
    bar.close()
    assert buf.getvalue().endswith("\n")


def test_progress_line_without_a_terminal_is_rate_limited() -> None:
    buf = io.StringIO()
    bar = batch_cmd.ProgressLine(buf, tty=False, interval=3600.0)
    for done in (10, 20, 30):
        bar(Progress(done=done, total=40, resumed=0, elapsed_s=1.0, counts={}))
    bar(Progress(done=40, total=40, resumed=0, elapsed_s=1.0, counts={}))
    lines = buf.getvalue().splitlines()
    assert len(lines) == 2 and "40/40" in lines[-1]


def test_dispatcher_runs_batch(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from nicert.cli import main

    code = main(["batch", "random:n=4,count=5,seed=3", "--out", str(tmp_path / "r.jsonl"),
                 "--backend", "serial"])
    assert code == 0
    assert "members: 5 (resumed 0, new 5)" in capsys.readouterr().out
    code = main(["batch", "random:n=4,count=5,seed=3", "--out", str(tmp_path / "r.jsonl")])
    assert code == 2 and "--resume" in capsys.readouterr().err
