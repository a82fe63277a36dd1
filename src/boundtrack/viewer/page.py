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
body {{ display: flex; flex-direction: column; }}
#meshcat-pane {{ position: relative; flex: 1 1 auto; min-height: 0; overflow: hidden; }}
#boundtrack-legend {{ flex: none; padding: 6px 10px; background: #f2f3f5; color: #222;
  border-top: 1px solid #c8ccd2; font-size: 13px; line-height: 1.45; }}
#boundtrack-legend:empty {{ display: none; }}
#boundtrack-legend .sw {{ display: inline-block; width: 11px; height: 11px; margin: 0 4px 0 0;
  vertical-align: -1px; border-radius: 2px; }}
#boundtrack-loading {{ position: absolute; left: 50%; top: 45%; transform: translate(-50%, -50%);
  padding: 8px 14px; background: rgba(255, 255, 255, 0.9); border-radius: 4px; color: #222;
  font-size: 15px; pointer-events: none; }}
</style>
</head>
<body>
<div id="meshcat-pane"><div id="boundtrack-loading">Loading the arm&hellip;</div></div>
<div id="boundtrack-legend">{legend}</div>
<script type="application/json" id="boundtrack-info">{info}</script>
{viewer_script}
<script>
window.boundtrack = JSON.parse(document.getElementById("boundtrack-info").textContent);
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{setup}
{loader}
viewer.gui.open();
</script>
</body>
</html>
"""

# The canvas fills the pane above the legend (meshcat sizes it to the window's height), and the
# arm stays hidden, a note counting the messages instead, until its animation (the scene's last
# message) has arrived: the arm then appears whole, already framed by the camera sent first.
_SETUP = """(function () {
  var pane = document.getElementById("meshcat-pane");
  var resize = viewer.set_3d_pane_size.bind(viewer);
  viewer.set_3d_pane_size = function (w, h) {
    resize(w === undefined ? pane.clientWidth : w, h === undefined ? pane.clientHeight : h);
  };
  viewer.set_3d_pane_size();
  var info = window.boundtrack, note = document.getElementById("boundtrack-loading");
  var arm = info.root ? viewer.scene_tree.find(info.root).object : null;
  if (arm) arm.visible = false;
  else { note.remove(); note = null; }  // a plain meshcat scene: nothing to wait for
  var handle = viewer.handle_command.bind(viewer), seen = 0;
  viewer.handle_command = function (cmd) {
    handle(cmd);
    seen += 1;
    if (!note) return;
    if (cmd.type === "set_animation") {
      if (arm) arm.visible = true;
      note.remove();
      note = null;
      info.loaded = true;
      viewer.set_dirty();
    } else if (info.messages) {
      note.textContent = "Loading the arm\u2026 " + seen + " of " + info.messages + " parts";
    }
  };
})();"""

_EMBEDDED_LOADER = """requestAnimationFrame(function () { setTimeout(function () {
  var lines = document.getElementById("boundtrack-scene").textContent.split("\\n");
  for (var i = 0; i < lines.length; i++) {
    if (!lines[i]) continue;
    var text = atob(lines[i]);
    var bytes = new Uint8Array(text.length);
    for (var j = 0; j < text.length; j++) bytes[j] = text.charCodeAt(j);
    viewer.handle_command_bytearray(bytes);
  }
}, 0); });"""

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

    ``legend`` is HTML shown in a strip under the view (never over it); ``meta`` is exposed to
    the page as ``window.boundtrack`` (its ``root``, a scene path, is hidden until the animation
    arrives; ``messages`` counts the scene's messages for the loading note).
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
        setup=_SETUP,
        loader=loader,
    )
