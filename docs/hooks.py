"""MkDocs hooks: the README as the home page and links that leave ``docs/`` kept working.

The Markdown is written for GitHub, where every link is relative to its file in the
repository; the site is built from ``docs/`` only.  Each page keeps one source:
``README.md`` is the home page and ``examples/tutorial.ipynb`` the tutorial (rendered by
mkdocs-jupyter), both added here as pages without a copy in ``docs/``.  Links are
rewritten from repository paths to site paths; other repository files a page links to
(an example script, a source module) are published as they are under ``source/``.
A link to a file that does not exist is left alone, so ``mkdocs build --strict`` reports it.
"""

from __future__ import annotations

import posixpath
import re
from pathlib import Path

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
PAGES_FROM_REPOSITORY = {"README.md": "index.md", "examples/tutorial.ipynb": "tutorial.ipynb"}
SOURCE_FOLDER = "source"
LINK_TARGET = re.compile(r"(?<=\]\()(?P<target>[^)\s#]+)")  # ](target  of inline links and images


def _site_path(repo_path: str) -> str:
    """Where the file at ``repo_path`` (relative to the repository) is in the site's sources."""
    if repo_path in PAGES_FROM_REPOSITORY:
        return PAGES_FROM_REPOSITORY[repo_path]
    if repo_path.startswith("docs/"):
        return repo_path.removeprefix("docs/")
    return f"{SOURCE_FOLDER}/{repo_path}"


def _repo_path(site_path: str) -> str:
    """The repository path of a page of the site (the inverse of _site_path for pages)."""
    for repo_path, page in PAGES_FROM_REPOSITORY.items():
        if page == site_path:
            return repo_path
    return f"docs/{site_path}"


def _linked_files(markdown: str, site_path: str):
    """(match of the link target, repository path) of each relative link to an existing file."""
    folder = posixpath.dirname(_repo_path(site_path))
    for match in LINK_TARGET.finditer(markdown):
        target = match["target"]
        if "://" in target or target.startswith(("/", "mailto:")):
            continue
        repo_path = posixpath.normpath(posixpath.join(folder, target))
        if not repo_path.startswith("../") and (ROOT / repo_path).is_file():
            yield match, repo_path


def _repository_file(repo_path: str, site_path: str, config) -> File:
    if site_path == posixpath.basename(repo_path):  # as a plain File: mkdocs-jupyter reads its src_dir
        return File(site_path, src_dir=str((ROOT / repo_path).parent), dest_dir=config.site_dir,
                    use_directory_urls=config.use_directory_urls)
    return File.generated(config, site_path, abs_src_path=str(ROOT / repo_path))


@event_priority(100)  # before mkdocs-jupyter turns the notebook into a page
def on_files(files: Files, config) -> Files:
    for repo_path, site_path in PAGES_FROM_REPOSITORY.items():
        files.append(_repository_file(repo_path, site_path, config))
    published = {file.src_uri for file in files}
    for page in [file for file in files if file.src_uri.endswith(".md")]:
        for _, repo_path in _linked_files(Path(page.abs_src_path).read_text(encoding="utf-8"), page.src_uri):
            site_path = _site_path(repo_path)
            if site_path not in published:
                files.append(_repository_file(repo_path, site_path, config))
                published.add(site_path)
    return files


def on_page_markdown(markdown: str, page, config, files) -> str:
    folder = posixpath.dirname(page.file.src_uri)
    pieces, end = [], 0
    for match, repo_path in _linked_files(markdown, page.file.src_uri):
        pieces += [markdown[end:match.start()], posixpath.relpath(_site_path(repo_path), folder or ".")]
        end = match.end()
    return "".join(pieces) + markdown[end:]
