"""Self-contained HTML reports: a run header, sections, paragraphs, tables and inline figures.

A report is built in memory and written atomically::

    report = HtmlReport("CoP sensitivity", collect_run_header())
    report.section("Results")
    report.paragraph("Vertical force of the right foot.")
    report.table(df)
    report.figure(fig, caption="Fig. 1")
    report.write(out_dir / "index.html")

The output opens offline: figures are embedded as base64 SVG data URIs (one isolated SVG
document per figure, so element ids of different figures cannot collide), the style sheet is
inline and nothing is loaded from the network. Videos are the one exception to "one file":
they stay files beside the page (:meth:`HtmlReport.video`, a relative path), which opens
offline as long as the directory stays together. Nothing is wider than the page: tables
scroll inside their own box.
"""

from __future__ import annotations

import base64
import html
import importlib.metadata
import io
import os
import platform
import re
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import NamedTuple

import matplotlib.pyplot as plt
import pandas as pd
from matplotlib.figure import Figure

import wbc
from wbc.outputs import write_atomic

#: Distributions whose version is recorded in the run header when installed.
DEFAULT_PACKAGES: tuple[str, ...] = (
    "numpy",
    "scipy",
    "pin",
    "mujoco",
    "pandas",
    "matplotlib",
    "sympy",
    "qpsolvers",
    "clarabel",
    "cvxpy",
    "icub-models",
)

_STYLE = """
body { font-family: sans-serif; max-width: 80em; margin: 1em auto; padding: 0 1em;
       line-height: 1.4; color: #222; }
h1 { border-bottom: 2px solid #444; padding-bottom: .1em; margin: .3em 0; font-size: 1.6em; }
h2 { border-bottom: 1px solid #bbb; padding-bottom: .1em; margin-top: 1.6em; }
h3 { margin-top: 1.2em; }
.scroll { overflow-x: auto; max-width: 100%; }
table { border-collapse: collapse; margin: .4em 0; font-size: .85em; }
th, td { border: 1px solid #ccc; padding: .2em .45em; text-align: left; vertical-align: top;
         overflow-wrap: break-word; }
th { background: #f0f0f0; }
td.num { text-align: right; white-space: nowrap; }
details.header { font-size: .85em; color: #444; margin: .2em 0 .4em; }
details.header table th { width: 12em; }
nav ul { list-style: none; padding: 0; margin: .3em 0; font-size: .85em; }
nav li { display: inline; margin-right: 1em; }
figure { margin: 1em 0; }
figure img, video, img.strip { max-width: 100%; height: auto; }
figcaption, .caption { font-size: .9em; color: #555; }
pre { background: #f7f7f7; padding: .6em; overflow-x: auto; font-size: .85em; }
.badge { display: inline-block; padding: 0 .35em; border-radius: .25em; font-weight: bold;
         white-space: nowrap; }
.ok { background: #d5efd5; color: #124d12; }
.warn { background: #fbe8b0; color: #5c4300; }
.bad { background: #f6cccc; color: #7a0b0b; }
.swatch { display: inline-block; width: 1.6em; height: .25em; vertical-align: middle;
          margin-right: .3em; }
"""


class RunHeader(NamedTuple):
    """Where and with what a report was produced.

    Attributes:
        wbc_version: Version of the installed ``wbc`` distribution (or of the imported package).
        python_version: ``platform.python_version()``, e.g. ``"3.11.9"``.
        packages: Installed distribution name to version, for the requested packages only.
        git_sha: Commit of the repository the ``wbc`` package lives in, or ``"unknown"``.
        date_utc: Creation time, ISO 8601 in UTC, seconds resolution.
        platform: ``platform.platform()``.
        cpu_model: CPU model name, or ``"unknown"``.
        cpu_count: Logical CPU count, or ``None`` when undeterminable.
    """

    wbc_version: str
    python_version: str
    packages: dict[str, str]
    git_sha: str
    date_utc: str
    platform: str
    cpu_model: str
    cpu_count: int | None

    def as_rows(self) -> list[tuple[str, str]]:
        """The header as ``(field, value)`` rows, in display order."""
        rows = [
            ("wbc", self.wbc_version),
            ("git commit", self.git_sha),
            ("date (UTC)", self.date_utc),
            ("python", self.python_version),
        ]
        rows += [(name, version) for name, version in self.packages.items()]
        rows += [
            ("platform", self.platform),
            ("CPU", self.cpu_model),
            ("logical cores", "unknown" if self.cpu_count is None else str(self.cpu_count)),
        ]
        return rows


def _wbc_version() -> str:
    try:
        return importlib.metadata.version("wbc")
    except importlib.metadata.PackageNotFoundError:
        return wbc.__version__


def installed_versions(packages: Sequence[str]) -> dict[str, str]:
    """Versions of the installed distributions among ``packages`` (missing ones are omitted).

    Args:
        packages: Distribution names as on PyPI (e.g. ``"pin"`` for pinocchio).

    Returns:
        Mapping name to version, in the order of ``packages``.
    """
    versions = {}
    for name in packages:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return versions


def _find_git_dir(start: Path) -> Path | None:
    for directory in (start, *start.parents):
        candidate = directory / ".git"
        if candidate.is_dir():
            return candidate
        if candidate.is_file():  # worktree or submodule: "gitdir: <path>"
            text = candidate.read_text(encoding="utf-8").strip()
            if text.startswith("gitdir:"):
                target = Path(text.removeprefix("gitdir:").strip())
                return target if target.is_absolute() else (directory / target).resolve()
    return None


def git_sha(start: Path | None = None) -> str:
    """Commit checked out in the repository containing ``start``, read from the ``.git`` files.

    No ``git`` process is run: ``HEAD`` is followed to its ref, looked up first as a loose ref
    and then in ``packed-refs`` (in the common directory of a worktree as well).

    Args:
        start: A path inside the repository; defaults to the directory of the ``wbc`` package.

    Returns:
        The 40-hex-digit commit, or ``"unknown"`` when not in a repository or unreadable.
    """
    start = Path(wbc.__file__).resolve().parent if start is None else Path(start).resolve()
    git_dir = _find_git_dir(start)
    if git_dir is None:
        return "unknown"
    try:
        head = (git_dir / "HEAD").read_text(encoding="utf-8").strip()
        if not head.startswith("ref:"):
            return head if re.fullmatch(r"[0-9a-f]{40}", head) else "unknown"
        ref = head.removeprefix("ref:").strip()
        common = git_dir
        if (git_dir / "commondir").is_file():
            common = git_dir / (git_dir / "commondir").read_text(encoding="utf-8").strip()
        for root in dict.fromkeys((git_dir, common)):
            loose = root / ref
            if loose.is_file():
                return loose.read_text(encoding="utf-8").strip()
            packed = root / "packed-refs"
            if packed.is_file():
                for line in packed.read_text(encoding="utf-8").splitlines():
                    parts = line.split()
                    if len(parts) == 2 and parts[1] == ref:
                        return parts[0]
    except OSError:
        return "unknown"
    return "unknown"


def cpu_model() -> str:
    """CPU model name from ``/proc/cpuinfo`` (Linux) or ``platform.processor()``, or "unknown"."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text(encoding="utf-8", errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Processor", "cpu model") and value.strip():
                return value.strip()
    return platform.processor() or "unknown"


def collect_run_header(packages: Sequence[str] = DEFAULT_PACKAGES) -> RunHeader:
    """Describe the current run: software versions, commit, UTC date and machine.

    Args:
        packages: Distributions whose versions are recorded when installed.
    """
    return RunHeader(
        wbc_version=_wbc_version(),
        python_version=platform.python_version(),
        packages=installed_versions(packages),
        git_sha=git_sha(),
        date_utc=datetime.now(UTC).replace(microsecond=0).isoformat(),
        platform=platform.platform(),
        cpu_model=cpu_model(),
        cpu_count=os.cpu_count(),
    )


def figure_svg(fig: Figure) -> bytes:
    """A matplotlib figure as a standalone SVG document (no creation date, so reproducible)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="svg", metadata={"Date": None})
    return buffer.getvalue()


def _slug(text: str, taken: set[str]) -> str:
    base = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "section"
    slug, i = base, 2
    while slug in taken:
        slug, i = f"{base}-{i}", i + 1
    taken.add(slug)
    return slug


class HtmlReport:
    """An HTML document assembled block by block, rendered as one self-contained file.

    Text arguments are plain text and are escaped; nothing passed in can inject markup.

    Args:
        title: Page title and top heading.
        header: Run header shown below the title; ``None`` omits it.
    """

    def __init__(self, title: str, header: RunHeader | None = None) -> None:
        self.title = title
        self._blocks: list[str] = []
        self._toc: list[tuple[str, str]] = []
        self._slugs: set[str] = set()
        self._header = ""
        if header is not None:
            rows = "".join(
                f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>"
                for k, v in header.as_rows()
            )
            summary = (
                f"wbc {header.wbc_version}, commit {header.git_sha[:10]}, {header.date_utc}, "
                f"{header.cpu_model} ({header.cpu_count} cores): versions and machine"
            )
            self._header = (
                f'<details class="header"><summary>{html.escape(summary)}</summary>'
                f"<table>{rows}</table></details>"
            )

    def section(self, title: str) -> None:
        """Start a section (an ``h2`` heading, listed in the table of contents)."""
        slug = _slug(title, self._slugs)
        self._toc.append((slug, title))
        self._blocks.append(f'<h2 id="{slug}">{html.escape(title)}</h2>')

    def paragraph(self, text: str) -> None:
        """Add a paragraph of plain text."""
        self._blocks.append(f"<p>{html.escape(text)}</p>")

    def preformatted(self, text: str) -> None:
        """Add a block of plain text shown as is (a configuration file, a log excerpt)."""
        self._blocks.append(f"<pre>{html.escape(text)}</pre>")

    def table(
        self,
        df: pd.DataFrame,
        caption: str | None = None,
        float_format: str = "{:.6g}",
        index: bool = False,
    ) -> None:
        """Add a table from a DataFrame (cells are escaped).

        Args:
            df: The data; column names become the header row.
            caption: Optional caption shown above the table.
            float_format: ``str.format`` pattern for float cells.
            index: Whether to show the DataFrame index as the first column.
        """
        body = df.to_html(
            index=index,
            border=0,
            escape=True,
            na_rep="",
            float_format=float_format.format,
        )
        if caption:
            self._blocks.append(f'<p class="caption">{html.escape(caption)}</p>')
        self._blocks.append(f'<div class="scroll">{body}</div>')

    def markup(self, trusted_html: str) -> None:
        """Add markup as is: for blocks composed by the caller, who escapes every text in
        it (``html.escape``)."""
        self._blocks.append(trusted_html)

    def begin_details(self, summary: str) -> None:
        """Start a collapsed block (``<details>``) shown by clicking ``summary``."""
        self._blocks.append(f"<details><summary>{html.escape(summary)}</summary>")

    def end_details(self) -> None:
        """Close the block opened by :meth:`begin_details`."""
        self._blocks.append("</details>")

    def video(
        self, src: str, width: int, caption: str | None = None, header_html: str = ""
    ) -> None:
        """Embed a video file by its path relative to the page (not inlined).

        Args:
            src: Relative path, e.g. ``videos/contact_switching.mp4``.
            width: Its width, px (narrower on a narrow page; ``header_html`` keeps to it).
            caption: Optional caption.
            header_html: Trusted markup shown right above the video (its tiles' labels).
        """
        cap = f"<figcaption>{html.escape(caption)}</figcaption>" if caption else ""
        self._blocks.append(
            f'<figure><div style="width:{int(width)}px;max-width:100%">{header_html}'
            f'<video controls muted loop preload="auto" style="width:100%" '
            f'src="{html.escape(src, quote=True)}"></video></div>{cap}</figure>'
        )

    def image_file(self, src: str, caption: str | None = None) -> None:
        """Embed an image file by its path relative to the page (not inlined)."""
        alt = html.escape(caption or "image", quote=True)
        cap = f"<figcaption>{html.escape(caption)}</figcaption>" if caption else ""
        self._blocks.append(
            f'<figure><img class="strip" alt="{alt}" '
            f'src="{html.escape(src, quote=True)}">{cap}</figure>'
        )

    def figure(self, fig: Figure, caption: str | None = None) -> bytes:
        """Embed a matplotlib figure inline as an SVG data URI, then close it (pyplot keeps
        every open figure alive).

        Args:
            fig: The figure.
            caption: Optional caption, also used as the image's alt text.

        Returns:
            The SVG document, for callers that also want it as a file.
        """
        svg = figure_svg(fig)
        plt.close(fig)
        uri = "data:image/svg+xml;base64," + base64.b64encode(svg).decode("ascii")
        alt = html.escape(caption or "figure", quote=True)
        cap = f"<figcaption>{html.escape(caption)}</figcaption>" if caption else ""
        self._blocks.append(f'<figure><img alt="{alt}" src="{uri}">{cap}</figure>')
        return svg

    def render(self) -> str:
        """The complete HTML document."""
        toc = ""
        if self._toc:
            items = "".join(f'<li><a href="#{s}">{html.escape(t)}</a></li>' for s, t in self._toc)
            toc = f"<nav><ul>{items}</ul></nav>"
        title = html.escape(self.title)
        body = "\n".join(self._blocks)
        return (
            '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
            f"<title>{title}</title>\n<style>{_STYLE}</style>\n</head>\n<body>\n"
            f"<h1>{title}</h1>\n{self._header}\n{toc}\n{body}\n</body>\n</html>\n"
        )

    def write(self, path: Path) -> Path:
        """Render and write the document atomically (see :func:`write_atomic`); returns ``path``."""
        return write_atomic(Path(path), self.render())
