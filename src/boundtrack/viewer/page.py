"""The replay page: one HTML template for the exported file and for the live server.

The exported page holds meshcat's viewer script and the scene inline (base64 msgpack messages, one
a line), so it opens offline; the live page loads the script from the server and receives the
scene over a WebSocket.
"""

from __future__ import annotations

import base64
import html as _html
import json
from collections.abc import Sequence
from pathlib import Path

import meshcat

#: meshcat's browser viewer script, shipped inside the meshcat package.
VIEWER_JS = Path(meshcat.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
html, body {{ margin: 0; height: 100%; overflow: hidden; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#boundtrack-legend {{ position: absolute; left: 8px; bottom: 8px; max-width: 62vw;
  padding: 6px 10px; background: rgba(255, 255, 255, 0.85); border-radius: 4px; color: #222;
  font-size: 13px; line-height: 1.45; pointer-events: none; }}
#boundtrack-legend .sw {{ display: inline-block; width: 11px; height: 11px; margin: 0 4px 0 0;
  vertical-align: -1px; border-radius: 2px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="boundtrack-legend">{legend}</div>
<script type="application/json" id="boundtrack-info">{info}</script>
{viewer_script}
<script>
window.boundtrack = JSON.parse(document.getElementById("boundtrack-info").textContent);
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{loader}
viewer.gui.open();
</script>
</body>
</html>
"""

_EMBEDDED_LOADER = """(function () {
  var lines = document.getElementById("boundtrack-scene").textContent.split("\\n");
  for (var i = 0; i < lines.length; i++) {
    if (!lines[i]) continue;
    var text = atob(lines[i]);
    var bytes = new Uint8Array(text.length);
    for (var j = 0; j < text.length; j++) bytes[j] = text.charCodeAt(j);
    viewer.handle_command_bytearray(bytes);
  }
})();"""

_LIVE_LOADER = 'viewer.connect("ws://" + location.host + "/ws");'


def _script_safe(text: str) -> str:
    """Text that may sit inside a <script> element without ending it."""
    return text.replace("</", "<\\/")


def render_page(
    messages: Sequence[bytes],
    title: str,
    legend: str,
    live: bool,
    meta: dict[str, object] | None = None,
) -> str:
    """The page showing ``messages`` (inline), or connecting to the live server (``live``).

    ``legend`` is HTML shown over the view; ``meta`` is exposed to the page as
    ``window.boundtrack``.
    """
    if live:
        viewer_script = '<script src="main.min.js"></script>'
        loader = _LIVE_LOADER
    else:
        js = VIEWER_JS.read_text(encoding="utf-8")
        scene = "\n".join(base64.b64encode(m).decode("ascii") for m in messages)
        viewer_script = (
            f"<script>{_script_safe(js)}</script>\n"
            f'<script type="application/octet-stream" id="boundtrack-scene">\n{scene}\n</script>'
        )
        loader = _EMBEDDED_LOADER
    return _PAGE.format(
        title=_html.escape(title),
        legend=legend,
        info=_script_safe(json.dumps(meta or {})),
        viewer_script=viewer_script,
        loader=loader,
    )
