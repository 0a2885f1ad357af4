"""Sphinx extension: every ``demos/demo_*.py`` becomes a page with the figures it makes.

At ``builder-inited`` each demo runs once with ``--tiny`` into ``docs/demos/<name>/`` (a folder
made for the build, not tracked), and its source is turned into MyST Markdown: the text cells
become prose, the code cells code blocks, and the figures the run wrote are shown at the end.
Both jupytext formats are read: *percent* (``# %%`` starts a cell, ``# %% [markdown]`` a text
cell) and *light* (a block of ``#`` comment lines between blank lines is text).  A demo that
fails fails the build.  ``FEGRAN_DOCS_SKIP_DEMOS=1`` renders the pages without running the demos
(no figures), for a quick look at the text.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import List, Tuple

#: the figures a demo's page shows (what it wrote into its output folder)
FIGURES = (".png", ".gif")


def cells(text: str) -> List[Tuple[str, str]]:
    """``[(kind, text)]`` with kind ``"markdown"`` or ``"code"``, for the percent or the light format."""
    lines = text.splitlines()
    if lines and lines[0].startswith("# ---"):          # a jupytext header: metadata only
        end = next(i for i in range(1, len(lines)) if lines[i].startswith("# ---"))
        lines = lines[end + 1:]
    if any(ln.startswith("# %%") for ln in lines):
        return _percent(lines)
    return _light(lines)


def _uncomment(block: List[str]) -> str:
    return "\n".join(ln[2:] if ln.startswith("# ") else ln.lstrip("#") for ln in block)


def _percent(lines: List[str]) -> List[Tuple[str, str]]:
    out, kind, block = [], None, []
    for ln in lines + ["# %%"]:
        if ln.startswith("# %%"):
            if kind is not None and "\n".join(block).strip():
                out.append((kind, _uncomment(block) if kind == "markdown" else "\n".join(block)))
            kind, block = ("markdown" if "[markdown]" in ln else "code"), []
        else:
            block.append(ln)
    return [(k, t.strip("\n")) for k, t in out]


def _light(lines: List[str]) -> List[Tuple[str, str]]:
    out: List[Tuple[str, str]] = []
    paragraphs, cur = [], []
    for ln in lines + [""]:
        if ln.strip() == "":
            if cur:
                paragraphs.append(cur)
            cur = []
        else:
            cur.append(ln)
    for par in paragraphs:
        kind = "markdown" if all(ln.startswith("#") for ln in par) else "code"
        text = _uncomment(par) if kind == "markdown" else "\n".join(par)
        if out and out[-1][0] == kind:
            out[-1] = (kind, out[-1][1] + "\n\n" + text)
        else:
            out.append((kind, text))
    return out


def markdown(demo: Path, figures: List[Path], page_dir: Path) -> str:
    parts = []
    for kind, text in cells(demo.read_text()):
        # a ``$$ ... $$`` display keeps its own lines; an indented command line stays a code line
        parts.append(text if kind == "markdown" else f"```python\n{text}\n```")
    parts.append(f"Source: `demos/{demo.name}`; run with `--tiny` for the figures below "
                 "(coarse settings: the numbers are the demo's own check, not converged values).")
    if figures:
        parts.append("## Figures of the tiny run\n")
        for fig in figures:
            rel = os.path.relpath(fig, page_dir)
            parts.append(f"```{{figure}} {rel}\n:width: 80%\n\n`{fig.relative_to(page_dir / demo.stem)}`\n```")
    return "\n\n".join(parts) + "\n"


def build_pages(app) -> None:
    src = Path(app.srcdir)
    root = src.parent
    pages = src / "demos"
    pages.mkdir(exist_ok=True)
    skip = os.environ.get("FEGRAN_DOCS_SKIP_DEMOS") == "1"
    for demo in sorted((root / "demos").glob("demo_*.py")):
        out = pages / demo.stem
        figures: List[Path] = []
        if not skip:
            if out.exists():
                shutil.rmtree(out)
            env = dict(os.environ, MPLBACKEND="Agg", OMP_NUM_THREADS="1")
            p = subprocess.run([sys.executable, str(demo), "--tiny", "--out", str(out)], cwd=str(root), env=env,
                               capture_output=True, text=True)
            if p.returncode != 0:
                raise RuntimeError(f"{demo.name} failed ({p.returncode}):\n{p.stderr[-3000:]}")
            figures = sorted(f for f in out.rglob("*") if f.suffix in FIGURES and "png/density_" not in str(f))
        text = markdown(demo, figures, pages)
        target = pages / f"{demo.stem}.md"
        if not target.exists() or target.read_text() != text:
            target.write_text(text)


def setup(app):
    app.connect("builder-inited", build_pages)
    return {"parallel_read_safe": True, "version": "1"}


if __name__ == "__main__":          # print the Markdown of one demo (no run)
    d = Path(sys.argv[1])
    sys.stdout.write(markdown(d, [], d.parent))
