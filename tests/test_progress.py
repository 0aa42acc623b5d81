"""The progress bar of `run` and `sweep`: counts, failures and an honest ETA."""

from __future__ import annotations

import io

import pytest

import gasbench.progress as progress
from gasbench.progress import Progress, hms


@pytest.mark.parametrize(("seconds", "text"), [(0.04, "0.0s"), (42.04, "42.0s"), (59.9, "59.9s"), (60, "1m00s"),
                                               (185, "3m05s"), (3600, "1h00m"), (7620, "2h07m")])
def test_hms(seconds, text):
    assert hms(seconds) == text


def test_progress_counts_failures_and_takes_its_eta_from_the_rate_after_the_first_result(monkeypatch):
    clock = iter([100.0, 130.0, 132.0, 134.0, 136.0, 138.0])  # start-up 30 s, then 2 s per item
    monkeypatch.setattr(progress.time, "perf_counter", lambda: next(clock))
    out = io.StringIO()
    bar = Progress(5, "sweep", stream=out, width=10)
    bar.step("ok")
    bar.step("error", "(seed 1: error)")
    bar.step("ok")
    lines = out.getvalue().split("\r")[1:]
    assert lines[0].startswith("sweep 1/5 [##--------] 30.0s, ETA 2m00s")  # no rate yet: 30 s per item
    assert lines[1].startswith("sweep 2/5 [####------] 32.0s, ETA 6.0s (1 error) (seed 1: error)")
    assert lines[2].startswith("sweep 3/5 [######----] 34.0s, ETA 4.0s (1 error)")  # 2 s per item since the first
    assert "\n" not in out.getvalue()
    bar.step("timeout")
    bar.step("ok")
    last = out.getvalue().split("\r")[-1]
    assert last.startswith("sweep 5/5 [##########] 38.0s, ETA 0.0s (1 error, 1 timeout)") and last.endswith("\n")


def test_progress_writes_to_stderr_by_default(capsys):
    Progress(1, "trials").step("ok", "(seed 0: ok)")
    captured = capsys.readouterr()
    assert captured.out == "" and "trials 1/1 [" in captured.err and "(seed 0: ok)" in captured.err
