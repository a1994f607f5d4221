"""``safetouch skin``: calibrate, simulate and monitor, through the real command line."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from safetouch.cli import main as safetouch_main
from safetouch.cli.skin import _parse_fault
from safetouch.errors import SkinError
from safetouch.skin.calibration import SkinCalibration


def main(argv: list[str]) -> int:
    """``safetouch skin ARGV``."""
    return safetouch_main(["skin", *argv])


def test_calibrate_simulated_and_from_samples(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, csv = tmp_path / "cal.json", tmp_path / "ref.csv"
    assert (
        main(
            [
                "calibrate",
                "--simulate",
                "--seed",
                "3",
                "--out",
                str(out),
                "--write-samples",
                str(csv),
            ]
        )
        == 0
    )
    assert "calibration of 32 pads" in capsys.readouterr().out
    cal = SkinCalibration.load(out)
    assert cal.pad_count == 32
    out2 = tmp_path / "cal2.json"
    assert main(["calibrate", "--samples", str(csv), "--out", str(out2)]) == 0
    cal2 = SkinCalibration.load(out2)
    for a, b in zip(cal.pads, cal2.pads, strict=True):
        np.testing.assert_allclose(a.force_map.y, b.force_map.y, rtol=1e-9)


def test_readout_picks_the_board_model_and_the_calibration(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--readout``: four_wire by default; ``paper`` fits a calibration that declares the
    paper board's unloaded ADC (r_in = ∞), here from a small paper board's samples."""
    from safetouch.cli import build_parser
    from safetouch.skin.calibration import write_samples_csv
    from safetouch.skin.fitting import simulate_reference_samples
    from safetouch.skin.paper_readout import UNLOADED_R_IN, make_skin

    parser = build_parser()
    for cmd in ("simulate --port x", "monitor --port x", "calibrate --simulate --out x"):
        assert parser.parse_args(["skin", *cmd.split()]).readout == "four_wire"
        assert parser.parse_args(["skin", *cmd.split(), "--readout", "paper"]).readout == "paper"
    with pytest.raises(SystemExit):
        parser.parse_args(["skin", "monitor", "--port", "x", "--readout", "tsc"])
    board = make_skin("paper", 2, noise=False)
    csv = tmp_path / "paper.csv"
    write_samples_csv(simulate_reference_samples(board, positions=3, repeats=1), csv)
    for readout in ("paper", "four_wire"):
        out = tmp_path / f"{readout}.json"
        assert (
            main(["calibrate", "--samples", str(csv), "--readout", readout, "--out", str(out)]) == 0
        )
        assert f"{readout} calibration of 2 pads" in capsys.readouterr().out
    paper, four = (SkinCalibration.load(tmp_path / f"{r}.json") for r in ("paper", "four_wire"))
    assert paper.electrical.r_in == UNLOADED_R_IN != four.electrical.r_in


def test_calibrate_needs_a_source(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "--out", str(tmp_path / "x.json")]) == 1
    assert "exactly one of --samples CSV or --simulate" in capsys.readouterr().err


def test_monitor_of_an_unopenable_port_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["monitor", "--port", str(tmp_path / "absent"), "--seconds", "0.5"]) == 1
    assert "cannot open serial port" in capsys.readouterr().err


def test_skin_is_registered_in_the_safetouch_command() -> None:
    from safetouch.cli import build_parser

    args = build_parser().parse_args(["skin", "calibrate", "--simulate", "--out", "x.json"])
    assert args.func.__name__ == "cmd_calibrate"


def test_simulate_and_monitor_over_a_pty(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # The monitor learns each pad's baseline from the untouched frames it first sees, so
    # it must start within the board's idle time (8 s: a loaded machine may take several
    # seconds to start it) and run into the first press (from 8 s on); the board runs
    # longer than that (it is stopped below), since its link goes away when it ends.
    link = tmp_path / "skin"
    monkeypatch.setenv("COLUMNS", "160")
    env = dict(os.environ, COLUMNS="150")
    sim = subprocess.Popen(
        [sys.executable, "-m", "safetouch.cli", "skin", "simulate", "--port", str(link),
         "--seconds", "60", "--idle", "8", "--period", "10", "--fault", "2.5:20:short:x"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
    )  # fmt: skip
    try:
        end = time.monotonic() + 20
        while not link.is_symlink() and time.monotonic() < end:
            time.sleep(0.05)
        assert link.is_symlink(), "the simulated board did not come up"
        assert main(["monitor", "--port", str(link), "--seconds", "10", "--refresh", "2"]) == 0
    finally:
        sim.terminate()
        out_sim, _ = sim.communicate(timeout=10)
    out = capsys.readouterr().out
    assert "frames/s" in out
    assert "TOUCH" in out
    assert "shorted electrodes (x layer)" in out
    assert "simulated board: 32 pads" in out_sim


@given(st.text(max_size=30))
def test_cli_fault_parser_only_raises_skin_errors(text: str) -> None:
    try:
        t, pad, fault = _parse_fault(text)
    except SkinError:
        return
    parts = text.split(":")
    assert (t, pad, fault.kind) == (float(parts[0]), int(parts[1]), parts[2])
