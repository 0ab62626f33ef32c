"""The fixed-seed fuzz runs (benchmarks/fuzz.py): no case may crash, hang or exhaust memory.

Structure-aware mutants of the sample logs, one core.  ``make test`` runs the
first 200 cases of seed 1 (about 8 s on a quiet machine); ``make test-long``
(marker ``long``, which ``.ci/run`` also runs) runs the 2,000 cases of the same
seed, a superset, since each case's mutant depends only on the seed and its
number.  The open-ended run (``python benchmarks/fuzz.py --cases 100000``) is a
benchmark.  The reader promises (logtool/io/__init__.py) at most 1 % of
single-FMT corruptions make a whole log unreadable.
"""

from __future__ import annotations

import json

import pytest

from test_corpus import fuzz


def _check_fuzz_run(tmp_path, cases: int) -> None:
    """Run ``cases`` cases of seed 1 and check the reader's contract held for every one."""
    code = fuzz.main(["--cases", str(cases), "--seed", "1", "--workers", "1", "--no-shared",
                      "--work", str(tmp_path), "--minimise-seconds", "30"])
    summary = json.loads((tmp_path / "summary.json").read_text())
    classes = summary["classes"]
    assert summary["cases"] == cases, summary
    for cls in fuzz.BAD_CLASSES:
        assert classes[cls] == 0, (cls, summary["failure_classes"])
    assert code == 0
    # most mutants are read, with damage warnings (seed 1: 491 of the first 500)
    assert classes["ok"] > 0.75 * cases, classes
    single = summary["single_fmt"]
    # one case in five is a single-FMT corruption (--single-fmt-share 0.2; seed 1: 97 of the first 500)
    assert single["cases"] > 0.1 * cases and single["unreadable_share"] <= 0.01, single
    assert summary["leaked_file_cases"] == 0 and summary["foreign_warning_cases"] == 0, summary
    assert summary["raw_message_cases"] == 0, summary["examples"]


def test_short_fuzz_run(tmp_path):
    _check_fuzz_run(tmp_path, 200)


@pytest.mark.long
def test_long_fuzz_run(tmp_path):
    _check_fuzz_run(tmp_path, 2000)
