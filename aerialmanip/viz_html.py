"""Kept for code that imports ``aerialmanip.viz_html``: the page is now :mod:`aerialmanip.viz.page`."""

from .viz.page import *  # noqa: F401,F403
from .viz.page import NAMESPACE_URIS, external_references, render_page, viewer_javascript, write_page  # noqa: F401
