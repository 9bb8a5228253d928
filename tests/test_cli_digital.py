"""``nicert certify --ts``, ``nicert verify`` on ZOH-NI files, ``nicert simulate --ts``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nicert import ZOHCertificate
from nicert.cli import main


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture
def zoh_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> Path:
    path = tmp_path / "zoh.json"
    rc, out, _ = _run(capsys, "certify", "--ts", "1e-5", "--out", str(path))
    assert rc == 0, out
    return path


def test_certify_ts_prints_and_saves(zoh_file: Path, capsys: pytest.CaptureFixture[str]
                                     ) -> None:
    z = ZOHCertificate.from_json(zoh_file.read_text())
    assert z.is_zoh_ni and z.ts == 1e-5 and z.verify().passed
    rc, out, _ = _run(capsys, "certify", "--ts", "1e-5")
    assert rc == 0
    assert "ZOH-NI status  zoh_ni" in out and "[ok  ] ZOH-NI: M <= 0" in out
    rc, out, _ = _run(capsys, "certify", "--ts", "2e-6", "--json")
    assert rc == 0 and json.loads(out)["format"] == "nicert-zoh-certificate"


def test_verify_dispatches_on_format(zoh_file: Path, capsys: pytest.CaptureFixture[str],
                                     tmp_path: Path) -> None:
    rc, out, _ = _run(capsys, "verify", str(zoh_file))
    assert rc == 0 and "(ZOH-NI)" in out and "verification   passed" in out
    # the continuous certificate still goes the old way
    cont = tmp_path / "cont.json"
    assert _run(capsys, "certify", "--out", str(cont))[0] == 0
    rc, out, _ = _run(capsys, "verify", str(cont))
    assert rc == 0 and "(ZOH-NI)" not in out


@pytest.mark.parametrize("edit", ["P", "ts", "tolerances"])
def test_verify_rejects_forged_files(zoh_file: Path, capsys: pytest.CaptureFixture[str],
                                     edit: str) -> None:
    d = json.loads(zoh_file.read_text())
    if edit == "P":
        d["P"] = (np.asarray(d["P"]) * 1.001).tolist()
    elif edit == "ts":
        d["ts"] = 2e-5
    else:
        d["P"] = (np.asarray(d["P"]) * 1.001).tolist()
        d["tolerances"] = {"nsd": 1e20, "equality": 1e6, "pd": 1e-300, "symmetry": 1.0,
                           "sampling": 1e20}
    zoh_file.write_text(json.dumps(d))
    rc, out, _ = _run(capsys, "verify", str(zoh_file))
    assert rc == 1 and "FAIL" in out
    if edit == "tolerances":
        assert "not used: checked with the defaults" in out
        with pytest.raises(SystemExit):  # no option trusts a file's tolerances
            _run(capsys, "verify", "--trust-tolerances", str(zoh_file))


@pytest.mark.parametrize("bad", ["0", "-1e-5", "nan", "x"])
def test_certify_bad_ts_exits_2(capsys: pytest.CaptureFixture[str], bad: str) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["certify", "--ts", bad])
    assert exc.value.code == 2


def test_verify_bad_tolerance_in_file_exits_2(zoh_file: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    d = json.loads(zoh_file.read_text())
    d["tolerances"]["nsd"] = -1.0
    zoh_file.write_text(json.dumps(d))
    rc, _, err = _run(capsys, "verify", str(zoh_file))
    assert rc == 2 and "nsd" in err


@pytest.mark.parametrize("rule", ["bimodal", "trimodal"])
def test_simulate_ts_rule(capsys: pytest.CaptureFixture[str], rule: str,
                          tmp_path: Path) -> None:
    rc, out, _ = _run(capsys, "simulate", "--ts", "1e-5", "--rule", rule, "--json",
                      "--plot", str(tmp_path))
    assert rc == 0
    s = json.loads(out)
    assert s["rule"] == rule and s["samples"] == 3001 and s["W_nonincreasing"]
    assert s["W_final"] < 1e-12 * s["W0"] and s["switches"] > 10
    assert Path(s["figures"][0]).exists()


def test_simulate_ts_violating_step_condition_exits_2(capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    rc, _, err = _run(capsys, "simulate", "--ts", "5e-5")  # omega_h T = 0.585 > k_h
    assert rc == 2 and "omega_h ts <= k_h" in err


def test_certify_ts_exit_codes_for_other_plants(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    from nicert import Plant

    bad = tmp_path / "not_ni.json"
    Plant([[-1.0]], [[1.0]], [[-1.0]], name="negative-lag").save(bad)
    rc, out, _ = _run(capsys, "certify", str(bad), "--ts", "0.1")
    assert rc == 3 and "ZOH-NI status  inconclusive" in out
    fed = tmp_path / "feedthrough.json"
    Plant([[-1.0]], [[1.0]], [[1.0]], [[0.5]], name="lag-with-D").save(fed)
    rc, _, err = _run(capsys, "certify", str(fed), "--ts", "0.1")
    assert rc == 2 and "D = 0" in err
