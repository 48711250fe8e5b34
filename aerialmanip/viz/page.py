"""A self-contained MeshCat page: the viewer's JavaScript inlined, the scene as commands.

This is what meshcat's ``Visualizer.static_html()`` produces (its server packs the
scene tree into one HTML file with ``main.min.js`` inlined), with three changes:

* the commands run synchronously, in the order they were issued (meshcat's page
  ``fetch``es each one from a ``data:`` URL, which resolves asynchronously);
* a legend and the flight's time are drawn over the 3-D view;
* :func:`external_references` checks that nothing is left to load from a network.

No network is needed to open the file: every resource is inline or a ``data:`` URL.
Importing this module is cheap; meshcat is imported when a page is rendered.
"""

from __future__ import annotations

import base64
import html
import json
import os
import re
from pathlib import Path

# XML namespace names: URIs that identify a vocabulary and are never fetched.
NAMESPACE_URIS = (
    "http://www.w3.org/",
    "http://www.collada.org/",
)

_URL = re.compile(r"""(?:https?:)?//[A-Za-z0-9][A-Za-z0-9.-]*\.[A-Za-z]{2,}[^\s"'<>()\\]*""")
_ATTRIBUTE = re.compile(r"""\b(?:src|href|action|poster)\s*=\s*["']([^"']*)["']""", re.IGNORECASE)
_CSS_URL = re.compile(r"""url\(\s*["']?((?:https?:)?//[^"')\s]*)""")


def viewer_javascript() -> str:
    """The MeshCat viewer bundle (three.js included) shipped with the meshcat package."""
    import warnings

    with warnings.catch_warnings():  # lazily: meshcat pulls in tornado and zmq, and warns about pyzmq
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat.servers.zmqserver as zmqserver

    return (Path(zmqserver.VIEWER_ROOT) / "main.min.js").read_text(encoding="utf-8")


def render_page(commands: list[bytes], *, title: str, legend: list[tuple[str, str]] | None = None,
                notes: list[str] | None = None, clock: dict | None = None) -> str:
    """The HTML of a MeshCat page that replays ``commands`` (msgpack-packed, in order).

    legend : (CSS colour, label) pairs drawn as swatches in a box at the bottom left.
    notes : lines of text under the legend (scales, robot, scenario).
    clock : ``{"t0": s, "speed": x, "duration": s}`` to show the flight time of the
        playing animation (``t0 + animation time * speed``), or None.
    """
    encoded = ",\n".join(json.dumps(base64.b64encode(command).decode("ascii")) for command in commands)
    swatches = "".join(
        f'<div class="row"><span class="swatch" style="background:{html.escape(colour)}"></span>'
        f"{html.escape(label)}</div>"
        for colour, label in (legend or [])
    )
    lines = "".join(f'<div class="note">{html.escape(line)}</div>' for line in (notes or []))
    overlay = ""
    if swatches or lines or clock:
        overlay = f'<div id="aerialmanip-legend"><div id="aerialmanip-clock"></div>{swatches}{lines}</div>'
    return _PAGE.format(
        title=html.escape(title),
        viewer=viewer_javascript(),
        commands=encoded,
        overlay=overlay,
        clock=json.dumps(clock),
    )


def external_references(page: str) -> list[str]:
    """What ``page`` would load from a network (http, https or protocol-relative URLs).

    Attributes (src, href, ...) and CSS ``url(...)`` must be ``data:`` URLs or
    fragments; any other absolute URL in the text (in scripts too) is reported, except
    XML namespace names (:data:`NAMESPACE_URIS`), which identify and are never fetched.
    An empty list means the page works offline.
    """
    found = []
    for pattern in (_ATTRIBUTE, _CSS_URL):
        for match in pattern.finditer(page):
            target = match.group(1).strip()
            if target and not target.startswith(("data:", "#", "blob:")):
                found.append(target)
    for match in _URL.finditer(page):
        url = match.group(0)
        if url.startswith("//"):
            # "//" also starts JavaScript comments; count it only where a URL is used
            # as one: quoted, as in "//cdn.example.com/x.js".
            before = page[max(0, match.start() - 1):match.start()]
            if before not in ("'", '"', "("):
                continue
        if not url.startswith(NAMESPACE_URIS):
            found.append(url)
    return list(dict.fromkeys(found))


def write_page(page: str, path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
  body {{ margin: 0; font-family: sans-serif; }}
  #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
  #aerialmanip-legend {{
    position: absolute; left: 8px; top: 8px; padding: 6px 9px;
    background: rgba(255, 255, 255, 0.78); border-radius: 4px; font-size: 12px;
    color: #222; line-height: 1.35; pointer-events: none;
  }}
  #aerialmanip-legend .swatch {{
    display: inline-block; width: 18px; height: 7px; margin-right: 6px;
    border-radius: 2px; vertical-align: middle;
  }}
  #aerialmanip-legend .note {{ color: #555; font-size: 11px; }}
  #aerialmanip-clock {{ font-weight: bold; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{overlay}
<script>
{viewer}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = [
{commands}
  ];
  function bytes(text) {{
    var raw = atob(text), out = new Uint8Array(raw.length);
    for (var i = 0; i < raw.length; i++) out[i] = raw.charCodeAt(i);
    return out;
  }}
  for (var i = 0; i < commands.length; i++) {{
    viewer.handle_command_bytearray(bytes(commands[i]));
  }}
  var clock = {clock};
  var label = document.getElementById("aerialmanip-clock");
  function show() {{
    if (clock && label) {{
      var t = clock.t0 + viewer.animator.time * clock.speed;
      label.textContent = "t = " + t.toFixed(2) + " s of " + clock.duration.toFixed(2) + " s"
        + (clock.speed !== 1 ? "  (x" + clock.speed + ")" : "");
    }}
  }}
  // MeshCat advances its animation in requestAnimationFrame callbacks.  A timer
  // advances it too (the same clock, so no faster): pages that get no animation frames
  // (hidden tabs, headless browsers running on virtual time) still play on time.
  setInterval(function () {{ viewer.animator.update(); show(); }}, 1000 / 30);
  // "page.html#t=1.5" shows the flight at t = 1.5 s (flight time), paused.
  var wanted = /(?:^#|&)t=([0-9.eE+-]+)/.exec(window.location.hash);
  if (wanted && clock && viewer.animator.duration > 0) {{
    viewer.animator.pause();
    viewer.animator.seek((parseFloat(wanted[1]) - clock.t0) / clock.speed);
    viewer.animator.display_progress((parseFloat(wanted[1]) - clock.t0) / clock.speed);
  }}
  (function frame() {{ show(); requestAnimationFrame(frame); }})();
}})();
</script>
</body>
</html>
"""
