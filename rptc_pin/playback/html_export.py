"""A meshcat scene recorded in-process and written as one self-contained HTML file.

:class:`RecordingWindow` stands in for meshcat's ``ViewerWindow`` (the ZeroMQ link to a
``meshcat-server``): a ``meshcat.Visualizer(window=RecordingWindow())`` accepts the same
commands (``set_object``, ``set_transform``, ``set_property``, ``set_animation``, ``delete``)
from any caller, Pinocchio's ``MeshcatVisualizer`` included, and keeps the latest state of
each scene node in meshcat's own :class:`meshcat.servers.tree.SceneTree`, exactly as the
server does. ``Visualizer.static_html()`` then asks the window for the scene and gets
:func:`render_html`'s page. No server process, port or network is involved.

The page differs from meshcat-server's ``get_scene`` page in three ways, all needed offline:

* the commands are decoded and applied **synchronously and in order** (meshcat's page uses one
  asynchronous ``fetch("data:...")`` per command, whose completion order is not guaranteed,
  and it emits the root node's animation first);
* **mesh instancing**: a mesh already sent for one node can be drawn again at another node
  with another material (:meth:`RecordingWindow.add_instance`), so a robot's meshes are
  embedded once however many runs (ghosts) show them;
* a small legend and a status line: ``<body data-rptc-status="loading|ready|error">``; once
  the first frames are drawn the console gets ``RPTC-PLAYBACK-READY commands=N duration=S
  remote_loads=0`` (``remote_loads`` counts http(s)/ws resources the page fetched), a script
  error ``RPTC-PLAYBACK-ERROR <message>``, and every ``console.error`` is prefixed
  ``RPTC-CONSOLE-ERROR``, so a scan of the browser's console log finds them.

Embedded data, in ``<script type="application/json">`` blocks:

* ``rptc-commands``: a JSON list of base64 strings, each one msgpack-encoded meshcat command
  (the bytes meshcat would send over its websocket);
* ``rptc-instances``: a JSON list of ``{"src", "dst", "color", "opacity"}`` (meshcat paths);
* ``rptc-animation``: one base64 msgpack ``set_animation`` command, or ``null``. It is applied
  last, after every object exists.

The viewer itself is meshcat's ``main.min.js`` (three.js, msgpack, dat.gui), inlined.
"""

from __future__ import annotations

import base64
import html
import json
from dataclasses import dataclass
from pathlib import Path

import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk

__all__ = ["LegendEntry", "RecordingWindow", "meshcat_viewer_js", "render_html"]


@dataclass(frozen=True)
class LegendEntry:
    """One line of the page's legend: a colour swatch and a text."""

    color: int  # 0xRRGGBB
    text: str


def meshcat_viewer_js() -> str:
    """The meshcat viewer's ``main.min.js``, as shipped in the installed meshcat package."""
    import meshcat

    path = Path(meshcat.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


def _split(path: str) -> list[str]:
    return [p for p in path.split("/") if p]


class RecordingWindow:
    """An in-process stand-in for meshcat's ``ViewerWindow`` that records the scene.

    Use it as ``meshcat.Visualizer(window=RecordingWindow())``. Commands update a
    :class:`~meshcat.servers.tree.SceneTree` with the rules of meshcat-server (``set_object``
    replaces a node's object and clears its properties, ``delete`` drops a subtree, a later
    ``set_transform`` replaces an earlier one).

    Attributes:
        title: the page title of :meth:`get_scene`.
        legend: lines of the page's legend.
        notes: extra lines shown under the legend (plain text).
    """

    zmq_url = None
    web_url = None
    server_proc = None

    def __init__(self, title: str = "rptc-pin playback") -> None:
        self.tree = SceneTree()
        self.animation: bytes | None = None
        self.instances: list[dict] = []
        self.title = title
        self.legend: list[LegendEntry] = []
        self.notes: list[str] = []

    def send(self, command) -> None:
        """Record one meshcat command (anything with a ``lower()`` giving a command dict)."""
        data = command.lower()
        kind = data["type"]
        packed = umsgpack.packb(data)
        path = _split(data.get("path", ""))
        if kind == "set_object":
            node = find_node(self.tree, path)
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            self.animation = packed
        elif kind == "delete":
            if path:
                find_node(self.tree, path[:-1]).pop(path[-1], None)
                prefix = "/" + "/".join(path)
                self.instances = [
                    s for s in self.instances if s["dst"] != prefix and not s["dst"].startswith(prefix + "/")
                ]
            else:
                self.tree = SceneTree()
                self.instances = []
        else:
            raise ValueError(f"RecordingWindow cannot record a '{kind}' command")

    def add_instance(self, src: str, dst: str, color: int, opacity: float) -> None:
        """Draw the mesh of node ``src`` again at node ``dst`` with a plain Phong material.

        The material is translucent (below opacity 1), writes no depth and is drawn just
        behind coincident surfaces, like rptc-pin's ghosts.

        Args:
            src: meshcat path of a node whose object is a mesh (``/meshcat/...``).
            dst: meshcat path of the new node.
            color: material colour, 0xRRGGBB.
            opacity: material opacity in (0, 1]; below 1 the material is transparent.
        """
        self.instances.append({"src": src, "dst": dst, "color": int(color), "opacity": float(opacity)})

    def has_object(self, path: str) -> bool:
        """Whether the node at meshcat path ``path`` holds an object."""
        node = self.tree
        for part in _split(path):
            if part not in node:
                return False
            node = node[part]
        return node.object is not None

    def commands(self) -> list[bytes]:
        """The scene as msgpack commands, parents before children, objects before properties."""
        out: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        return out

    def get_scene(self) -> str:
        """The self-contained HTML page of the recorded scene (what ``static_html()`` returns)."""
        return render_html(
            self.commands(),
            instances=self.instances,
            animation=self.animation,
            title=self.title,
            legend=self.legend,
            notes=self.notes,
        )

    # ViewerWindow's other entry points have no meaning without a server.
    def open(self):  # pragma: no cover - trivial
        raise RuntimeError("a RecordingWindow has no server to open; write get_scene() to a file")

    def wait(self):  # pragma: no cover - trivial
        raise RuntimeError("a RecordingWindow has no browser to wait for")


def _json_script(obj) -> str:
    # "<" can never close the <script> element once escaped.
    return json.dumps(obj, separators=(",", ":")).replace("<", "\\u003c")


_BOOT_JS = r"""
(function () {
  "use strict";
  var status = document.getElementById("rptc-status");
  // Tag console errors so that a log scan finds them (the console log has no level).
  var consoleError = console.error.bind(console);
  console.error = function () {
    consoleError.apply(null, ["RPTC-CONSOLE-ERROR"].concat(Array.prototype.slice.call(arguments)));
  };
  window.addEventListener("error", function (e) {
    document.body.setAttribute("data-rptc-status", "error");
    status.textContent = "playback failed: " + e.message;
    consoleError("RPTC-PLAYBACK-ERROR " + e.message);
  });
  function bytes(b64) {
    var s = atob(b64), a = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
    return a;
  }
  function split(p) { return p.split("/").filter(function (x) { return x.length > 0; }); }
  function embedded(id) { return JSON.parse(document.getElementById(id).textContent); }

  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  window.viewer = viewer;
  var commands = embedded("rptc-commands");
  commands.forEach(function (c) { viewer.handle_command_bytearray(bytes(c)); });
  var THREE = MeshCat.THREE;
  embedded("rptc-instances").forEach(function (s) {
    var src = viewer.scene_tree.find(split(s.src).concat(["<object>"])).object;
    if (!src || !src.geometry) throw new Error("rptc: no mesh to instance at " + s.src);
    var material = new THREE.MeshPhongMaterial({
      color: s.color, transparent: s.opacity < 1, opacity: s.opacity, depthWrite: false,
      polygonOffset: true, polygonOffsetFactor: 2, polygonOffsetUnits: 2
    });
    var obj = new THREE.Mesh(src.geometry, material);
    obj.matrix.copy(src.matrix);
    obj.matrix.decompose(obj.position, obj.quaternion, obj.scale);
    obj.castShadow = true;
    obj.receiveShadow = true;
    viewer.set_object(split(s.dst), obj);
  });
  var animation = embedded("rptc-animation");
  if (animation !== null) viewer.handle_command_bytearray(bytes(animation));
  viewer.set_dirty();
  document.body.setAttribute("data-rptc-status", "ready");
  requestAnimationFrame(function () {
    requestAnimationFrame(function () {
      var a = viewer.animator;
      var remote = performance.getEntriesByType("resource").filter(function (r) {
        return /^(https?|wss?):/.test(r.name);
      }).length;
      console.log("RPTC-PLAYBACK-READY commands=" + commands.length +
                  " duration=" + (a ? a.duration : 0) + " remote_loads=" + remote);
    });
  });
})();
"""

_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
  body {{ margin: 0; }}
  #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
  #rptc-legend {{ position: absolute; left: 8px; top: 8px; padding: 6px 9px;
    background: rgba(255, 255, 255, 0.78); border-radius: 4px; color: #222;
    font: 12px/1.45 sans-serif; pointer-events: none; max-width: 45vw; }}
  #rptc-legend .sw {{ display: inline-block; width: 18px; height: 4px; margin: 0 6px 3px 0;
    vertical-align: middle; }}
  #rptc-legend .note {{ color: #555; }}
  #rptc-status {{ color: #b00; }}
</style>
</head>
<body data-rptc-status="loading">
<div id="meshcat-pane"></div>
<div id="rptc-legend"><b>{title}</b><br>{legend}<span id="rptc-status"></span></div>
<script>
{viewer_js}
</script>
<script type="application/json" id="rptc-commands">{commands}</script>
<script type="application/json" id="rptc-instances">{instances}</script>
<script type="application/json" id="rptc-animation">{animation}</script>
<script>{boot_js}</script>
</body>
</html>
"""


def render_html(
    commands: list[bytes],
    *,
    instances: list[dict] | None = None,
    animation: bytes | None = None,
    title: str = "rptc-pin playback",
    legend: list[LegendEntry] | None = None,
    notes: list[str] | None = None,
) -> str:
    """The self-contained page: meshcat's viewer, the commands, instances and animation.

    Args:
        commands: msgpack-encoded meshcat commands, applied in order.
        instances: mesh instances (see :meth:`RecordingWindow.add_instance`), applied next.
        animation: one msgpack-encoded ``set_animation`` command, applied last.
        title: page title and legend heading.
        legend: colour/text lines of the legend.
        notes: plain-text lines under the legend.

    Returns:
        The HTML text. It loads nothing from the network.
    """
    viewer_js = meshcat_viewer_js().replace("</script", "<\\/script")
    lines = [
        f'<span class="sw" style="background:#{e.color:06x}"></span>{html.escape(e.text)}<br>' for e in legend or ()
    ]
    lines += [f'<span class="note">{html.escape(n)}</span><br>' for n in notes or ()]
    return _PAGE.format(
        title=html.escape(title),
        legend="".join(lines),
        viewer_js=viewer_js,
        commands=_json_script([base64.b64encode(c).decode("ascii") for c in commands]),
        instances=_json_script(list(instances or ())),
        animation=_json_script(base64.b64encode(animation).decode("ascii") if animation is not None else None),
        boot_js=_BOOT_JS,
    )
