"""Live view of the FDA graph in Foxglove: a WebSocket server of the Foxglove protocol whose
channels are the graph's topics, their messages the raw CDR bytes taken from DDS.

No rclpy here (the node, :mod:`fda_bringup.foxglove_bridge_node`, converts): which topics are
channels (:data:`LIVE_TOPICS`), the ros2msg schema of each type (:func:`ros2msg_schema`, the
text rosbag2 and this project's bags embed), which channels clients want
(:class:`ClientDemand`), and :class:`LiveView`, the server with its channels.

A channel is logged to only while a client subscribes to it: the node subscribes to a topic on
DDS only then (:meth:`LiveView.changes`), so with no client connected the bridge costs the graph
nothing but a timer. The fda topics are reliable and transient-local: a topic subscribed late
still delivers the last ``QUEUE_DEPTH`` samples of each publisher, so a client that connects
mid-run sees the recent past at once.

The server speaks the Foxglove WebSocket protocol (subprotocol ``foxglove.sdk.v1`` of
foxglove-sdk, the same protocol as ``foxglove.websocket.v1`` under its current name); messages
go out with encoding ``cdr``, schemas with encoding ``ros2msg``.
"""
from __future__ import annotations

import threading
from typing import Mapping

import foxglove
from fda_ros.topics import DIAGNOSTICS, EMERGENCY, TYPES

from .bag import fda_typestore

# Every fda topic (relative name) and its message type, plus the emergency flag and the
# nodes' health: what a live view shows.
LIVE_TOPICS = {
    **TYPES,
    EMERGENCY: 'diagnostic_msgs/msg/DiagnosticStatus',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
}

DEFAULT_HOST = '127.0.0.1'   # this machine only
DEFAULT_PORT = 8765          # Foxglove's usual port
MESSAGE_ENCODING = 'cdr'
SCHEMA_ENCODING = 'ros2msg'


def ros2msg_schema(msgtype: str, *, typestore=None) -> str:
    """The ros2msg schema text of ``msgtype`` (``pkg/msg/Name``).

    The type's .msg definition, then that of every type it uses, each after a line of 80 ``=``
    and a ``MSG: pkg/Name`` line, as rosbag2 writes MCAP schemas (rosbags generates it: the
    same text :class:`fda_bringup.bag.BagRecorder` embeds in the bags).

    Parameters
    ----------
    msgtype : str
        Message type, e.g. ``fda_msgs/msg/PlantOutput``.
    typestore : rosbags Typestore, optional
        Where the definitions come from; default: Jazzy's with the installed fda_msgs.

    Raises
    ------
    KeyError
        If the type store does not know ``msgtype`` or a type it uses.
    """
    store = typestore or fda_typestore()
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text


class ClientDemand:
    """Which channels the connected clients subscribe to: the server's listener.

    foxglove-sdk calls :meth:`on_subscribe` and :meth:`on_unsubscribe` from its own threads
    (a client's unsubscribe also on its disconnect); :meth:`topics` is safe from any thread.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pairs: dict = {}   # (client id, channel id) -> channel topic

    def on_subscribe(self, client, channel) -> None:
        with self._lock:
            self._pairs[(client.id, channel.id)] = channel.topic

    def on_unsubscribe(self, client, channel) -> None:
        with self._lock:
            self._pairs.pop((client.id, channel.id), None)

    def topics(self) -> frozenset:
        """Channel topics at least one client subscribes to."""
        with self._lock:
            return frozenset(self._pairs.values())

    def clients(self) -> int:
        """Clients subscribed to at least one channel (count)."""
        with self._lock:
            return len({client for client, _ in self._pairs})


class LiveView:
    """A Foxglove WebSocket server with one ``cdr`` channel per topic.

    It has a context of its own, so that two views (tests, two graphs in one process) never
    share channels. :meth:`close` stops the server; call it on every exit path.

    Parameters
    ----------
    topics : mapping of str to str
        Channel topic (the fully qualified ROS name, e.g. ``/plant/output``) -> message type.
    host : str
        Address the server binds to; 127.0.0.1 serves this machine only.
    port : int
        TCP port; 0 takes a free one (:attr:`port` says which).
    name : str
        Server name shown by clients.
    typestore : rosbags Typestore, optional
        Where the schemas come from (see :func:`ros2msg_schema`).

    Raises
    ------
    KeyError
        If a message type is unknown.
    RuntimeError
        If the server cannot listen on ``host``:``port`` (e.g. the port is taken).
    """

    def __init__(self, topics: Mapping[str, str], *, host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT, name: str = 'fda', typestore=None) -> None:
        store = typestore or fda_typestore()
        self.context = foxglove.Context()
        self.demand = ClientDemand()
        self.types = dict(topics)
        self.channels = {
            topic: foxglove.Channel(
                topic, message_encoding=MESSAGE_ENCODING, context=self.context,
                schema=foxglove.Schema(name=msgtype, encoding=SCHEMA_ENCODING,
                                       data=ros2msg_schema(msgtype, typestore=store).encode()))
            for topic, msgtype in self.types.items()}
        self.host = host
        self.count = 0   # messages logged (count)
        self.server = foxglove.start_server(name=name, host=host, port=port,
                                            context=self.context, server_listener=self.demand)
        self.closed = False

    @property
    def port(self) -> int:
        """The TCP port the server listens on."""
        return self.server.port

    @property
    def url(self) -> str:
        """The server's address, as the Foxglove app's 'Open connection' takes it."""
        return f'ws://{self.host}:{self.port}'

    def changes(self, subscribed) -> tuple[list, list]:
        """What to subscribe to on DDS and what to drop, given the topics ``subscribed`` now.

        Returns
        -------
        (list of str, list of str)
            Channel topics clients want that are not subscribed, and subscribed ones no
            client wants any more (sorted).
        """
        wanted = self.demand.topics() & self.channels.keys()
        subscribed = set(subscribed)
        return sorted(wanted - subscribed), sorted(subscribed - wanted)

    def log(self, topic: str, raw: bytes, log_time_ns: int) -> None:
        """Send one message of ``topic`` to its subscribed clients.

        Parameters
        ----------
        topic : str
            Channel topic.
        raw : bytes
            The serialized message as DDS delivered it: CDR with its 4-byte encapsulation
            header, sent as it is.
        log_time_ns : int
            When it was received (ns since the epoch).
        """
        self.channels[topic].log(raw, log_time=log_time_ns)
        self.count += 1

    def close(self) -> None:
        """Stop the server (clients are disconnected) and close the channels."""
        if self.closed:
            return
        self.closed = True
        self.server.stop()
        for channel in self.channels.values():
            channel.close()
