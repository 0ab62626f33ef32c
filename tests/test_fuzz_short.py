"""The short fixed-seed fuzz run (benchmarks/fuzz.py): no case may crash, hang or exhaust memory.

2,000 structure-aware mutants of the sample logs (about a minute on one
core); the long run (``python benchmarks/fuzz.py --cases 100000``) is a
benchmark.  The reader promises (logtool/io/__init__.py) at most 1 % of
single-FMT corruptions make a whole log unreadable.
"""

from __future__ import annotations

import json

from test_corpus import fuzz


def test_short_fuzz_run(tmp_path, capsys):
    code = fuzz.main(["--cases", "2000", "--seed", "1", "--workers", "1", "--no-shared",
                      "--work", str(tmp_path), "--minimise-seconds", "30"])
    summary = json.loads((tmp_path / "summary.json").read_text())
    classes = summary["classes"]
    assert summary["cases"] == 2000, summary
    for cls in fuzz.BAD_CLASSES:
        assert classes[cls] == 0, (cls, summary["failure_classes"])
    assert code == 0
    assert classes["ok"] > 1500, classes  # most mutants are read, with damage warnings
    single = summary["single_fmt"]
    assert single["cases"] > 200 and single["unreadable_share"] <= 0.01, single
    assert summary["leaked_file_cases"] == 0 and summary["foreign_warning_cases"] == 0, summary
    assert summary["raw_message_cases"] == 0, summary["examples"]
