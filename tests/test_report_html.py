"""The self-contained HTML report builder: header, tables, inline figures, atomic writes."""

from __future__ import annotations

import base64
import re
from datetime import datetime

import pandas as pd
import pytest
from matplotlib.figure import Figure

import wbc.outputs
from wbc.report.html import HtmlReport, collect_run_header, git_sha, write_atomic

SHA = "0123456789abcdef0123456789abcdef01234567"


def _figure() -> Figure:
    fig = Figure(figsize=(3, 2))
    ax = fig.subplots()
    ax.plot([0, 1, 2], [1, 0, 1], label="<curve>")
    ax.legend()
    return fig


def test_run_header_records_versions_commit_date_and_machine():
    header = collect_run_header(packages=("numpy", "pandas", "no-such-distribution-xyz"))
    assert set(header.packages) == {"numpy", "pandas"}
    assert header.packages["numpy"] == __import__("numpy").__version__
    assert header.wbc_version
    assert re.fullmatch(r"[0-9a-f]{40}|unknown", header.git_sha)
    assert datetime.fromisoformat(header.date_utc).utcoffset().total_seconds() == 0
    assert header.cpu_count is None or header.cpu_count >= 1
    assert header.cpu_model and header.platform and header.python_version
    rows = dict(header.as_rows())
    assert rows["wbc"] == header.wbc_version and rows["numpy"] == header.packages["numpy"]


def test_git_sha_reads_loose_packed_and_detached_heads(tmp_path):
    assert git_sha(tmp_path) == "unknown"
    git = tmp_path / "repo" / ".git"
    (git / "refs" / "heads").mkdir(parents=True)
    (git / "HEAD").write_text("ref: refs/heads/main\n")
    assert git_sha(tmp_path / "repo") == "unknown"  # branch without commits
    (git / "packed-refs").write_text(f"# pack-refs with: peeled\n{SHA} refs/heads/main\n")
    nested = tmp_path / "repo" / "a" / "b"
    nested.mkdir(parents=True)
    assert git_sha(nested) == SHA
    other = SHA[::-1]
    (git / "refs" / "heads" / "main").write_text(other + "\n")
    assert git_sha(nested) == other  # a loose ref wins over packed-refs
    (git / "HEAD").write_text(SHA + "\n")
    assert git_sha(nested) == SHA


def test_table_paragraph_and_section_escape_their_text():
    report = HtmlReport("T <1>")
    report.section("A & B")
    report.section("A & B")
    report.paragraph("x < y <script>")
    report.table(pd.DataFrame({"col<": ["<b>bold</b>"], "v": [1.23456789]}), caption="c&c")
    page = report.render()
    assert "<script>" not in page and "&lt;script&gt;" in page
    assert "&lt;b&gt;bold&lt;/b&gt;" in page and "col&lt;" in page and "1.23457" in page
    assert 'id="a-b"' in page and 'id="a-b-2"' in page  # unique anchors
    assert "<title>T &lt;1&gt;</title>" in page


def test_figure_is_embedded_inline_and_opens_offline():
    report = HtmlReport("figures", collect_run_header(packages=("numpy",)))
    svg = report.figure(_figure(), caption="Fig. 1 <a>")
    page = report.render()
    match = re.search(r'src="data:image/svg\+xml;base64,([A-Za-z0-9+/=]+)"', page)
    assert match is not None
    decoded = base64.b64decode(match.group(1))
    assert decoded == svg and b"<svg" in decoded
    assert "Fig. 1 &lt;a&gt;" in page
    # Nothing is fetched: every src/href is a data URI or an in-page anchor.
    assert not re.search(r'(?:src|href)="(?!data:|#)', page)
    assert "<link" not in page and "<script" not in page
    assert b"<script" not in decoded and b'xlink:href="http' not in decoded


def test_write_is_atomic_and_replaces(tmp_path):
    target = tmp_path / "sub" / "index.html"
    report = HtmlReport("one")
    assert report.write(target) == target
    assert "<h1>one</h1>" in target.read_text(encoding="utf-8")
    HtmlReport("two").write(target)
    assert "<h1>two</h1>" in target.read_text(encoding="utf-8")
    assert [p.name for p in target.parent.iterdir()] == ["index.html"]
    write_atomic(tmp_path / "data.bin", b"\x00\x01")
    assert (tmp_path / "data.bin").read_bytes() == b"\x00\x01"


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "index.html"
    target.write_text("old", encoding="utf-8")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(wbc.outputs.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        HtmlReport("new").write(target)
    assert target.read_text(encoding="utf-8") == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["index.html"]


def test_preformatted_text_is_escaped_and_kept() -> None:
    from wbc.report.html import HtmlReport

    report = HtmlReport("t")
    report.preformatted("a: 1\n  <b>: 2\n")
    page = report.render()
    assert "<pre>a: 1\n  &lt;b&gt;: 2\n</pre>" in page
