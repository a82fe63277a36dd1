"""A meshcat window that keeps the scene: what the exported page embeds and the live server
sends, without meshcat's own server."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import umsgpack

from ..errors import ViewerError
from .page import render_page


@dataclass
class _Node:
    """The latest meshcat commands of one scene path, and its children (as meshcat's server
    keeps them)."""

    object: bytes | None = None
    transform: bytes | None = None
    properties: dict[str, bytes] = field(default_factory=dict)
    children: dict[str, _Node] = field(default_factory=dict)

    def find(self, path: Sequence[str]) -> _Node:
        node = self
        for name in path:
            node = node.children.setdefault(name, _Node())
        return node

    def walk(self) -> Iterator[_Node]:
        yield self
        for child in self.children.values():
            yield from child.walk()


class SceneRecorder:
    """A meshcat window that keeps the scene instead of sending it to a meshcat server.

    ``meshcat.Visualizer(window=SceneRecorder())`` accepts every drawing command; the recorder
    keeps the latest object, transform and properties of each path, and the animation, as the
    packed (msgpack) messages meshcat's browser viewer reads. :meth:`messages` gives them parents
    first and the animation last (it refers to objects by path, so they must exist before it).
    Listeners (the live server) receive each command as it arrives.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._root = _Node()
        self._animation: bytes | None = None
        self._listeners: list[Callable[[bytes], None]] = []
        self.web_url = ""  # read by meshcat.Visualizer.url()

    def send(self, command: Any) -> None:
        data = command.lower()
        packed = umsgpack.packb(data)
        kind = data["type"]
        path = [p for p in str(data.get("path", "")).split("/") if p]
        with self._lock:
            if kind == "set_object":
                node = self._root.find(path)
                node.object = packed
                node.properties.clear()
            elif kind == "set_transform":
                self._root.find(path).transform = packed
            elif kind == "set_property":
                self._root.find(path).properties[str(data["property"])] = packed
            elif kind == "set_animation":
                self._animation = packed
            elif kind == "delete":
                if path:
                    self._root.find(path[:-1]).children.pop(path[-1], None)
                else:
                    self._root, self._animation = _Node(), None
            else:
                raise ViewerError(f"meshcat command {kind!r} cannot be recorded in a scene")
            listeners = list(self._listeners)
        for listener in listeners:
            listener(packed)

    def messages(self) -> list[bytes]:
        """The packed commands that rebuild the scene in a fresh browser viewer."""
        with self._lock:
            out: list[bytes] = []
            for node in self._root.walk():
                if node.object is not None:
                    out.append(node.object)
                out.extend(node.properties.values())
                if node.transform is not None:
                    out.append(node.transform)
            if self._animation is not None:
                out.append(self._animation)
            return out

    def add_listener(self, listener: Callable[[bytes], None]) -> None:
        with self._lock:
            self._listeners.append(listener)

    def remove_listener(self, listener: Callable[[bytes], None]) -> None:
        with self._lock:
            if listener in self._listeners:
                self._listeners.remove(listener)

    def get_scene(self) -> str:
        """The scene as one self-contained HTML page (``Visualizer.static_html()`` calls this)."""
        return render_page(self.messages(), title="meshcat scene", legend="", live=False)

    def wait(self) -> str:
        """Return at once: a recorded scene never waits for a browser to connect."""
        return "ok"

    def open(self) -> SceneRecorder:
        return self

    def close(self) -> None:
        """Nothing to close: a recorded scene holds no connection (``Visualizer.close()``)."""
