"""The Bokeh embedding convention of report/interactive.py."""

from __future__ import annotations

from pathlib import Path

from bokeh.plotting import figure

from logtool.report import interactive as I


def _fig():
    f = figure(width=300, height=200)
    f.line([0, 1, 2], [1.0, 2.0, 1.5])
    return f


def test_static_files_are_written_and_each_page_reaches_them(tmp_path):
    names = I.write_static(tmp_path)
    assert names and all((tmp_path / n).stat().st_size > 100_000 for n in names)
    # a page one folder down reaches the same files through "../"
    for n in names:
        assert f'src="../{n}"' in I.head("../")
        assert (Path(tmp_path) / "sub" / ".." / n).resolve() == (tmp_path / n).resolve()


def test_embed_names_elements_in_order_so_the_same_page_is_the_same_bytes():
    s1, d1 = I.embed([_fig(), _fig()])
    s2, d2 = I.embed([_fig(), _fig()])
    assert len(d1) == 2 and 'id="lt-1"' in d1[0] and 'data-root-id="m1"' in d1[0]
    assert "lt-1" in s1 and '"m1"' in s1
    assert not I._UUID.search(s1 + "".join(d1)), "a random id is left"
    assert (s1, d1) == (s2, d2)
    assert I.embed([]) == ("", [])
