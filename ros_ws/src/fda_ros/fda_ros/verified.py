"""A subscription that hands each message over with the gid of the publisher that sent it
(node side: imports rclpy).

rclpy 7.1 (Jazzy) gives a callback's ``msg_info`` only timestamps and sequence numbers, not the
publisher gid that rmw_message_info_t carries. This subscription takes its messages itself with
``rcl_take_serialized_message`` (ctypes, librcl of the running ROS) to read that gid, and
deserializes them with rclpy. It is a Waitable, so the lean executor and rclpy's stock ones
serve it alike; QoS-event handlers (deadline, liveliness) come with it as for any subscription.
"""
from __future__ import annotations

import ctypes
import ctypes.util

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.type_support import check_is_valid_msg_type
from rclpy.waitable import NumberOfEntities, Waitable

from fda_core.errors import FdaError

_GID_SIZE = 16              # RMW_GID_STORAGE_SIZE of Jazzy's rmw/types.h
_TAKE_FAILED = 401          # RCL_RET_SUBSCRIPTION_TAKE_FAILED: nothing to take
_BUFFER = 4096              # initial serialized-message capacity (bytes); rmw grows it


class _Allocator(ctypes.Structure):
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _Uint8Array(ctypes.Structure):   # rcutils_uint8_array_t = rcl_serialized_message_t
    _fields_ = [('buffer', ctypes.POINTER(ctypes.c_uint8)), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


class _Gid(ctypes.Structure):          # rmw_gid_t
    _fields_ = [('implementation_identifier', ctypes.c_char_p),
                ('data', ctypes.c_uint8 * _GID_SIZE)]


class _MessageInfo(ctypes.Structure):  # rmw_message_info_t
    _fields_ = [('source_timestamp', ctypes.c_int64), ('received_timestamp', ctypes.c_int64),
                ('publication_sequence_number', ctypes.c_uint64),
                ('reception_sequence_number', ctypes.c_uint64), ('publisher_gid', _Gid),
                ('from_intra_process', ctypes.c_bool)]


_LIBS = None


def _libs():
    global _LIBS
    if _LIBS is None:
        # rclpy has loaded both already, so dlopen by name returns them at once; find_library
        # (which runs ldconfig, tens of ms that a node's start-up would block on) only if not.
        try:
            rcl, rcutils = ctypes.CDLL('librcl.so'), ctypes.CDLL('librcutils.so')
        except OSError:
            try:
                rcl = ctypes.CDLL(ctypes.util.find_library('rcl'))
                rcutils = ctypes.CDLL(ctypes.util.find_library('rcutils'))
            except (OSError, TypeError) as err:
                raise FdaError('cannot load librcl/librcutils to verify publishers: '
                               f'{err}') from err
        rcutils.rcutils_get_default_allocator.restype = _Allocator
        rcutils.rcutils_uint8_array_init.argtypes = [
            ctypes.POINTER(_Uint8Array), ctypes.c_size_t, ctypes.POINTER(_Allocator)]
        rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(_Uint8Array)]
        rcl.rcl_take_serialized_message.argtypes = [
            ctypes.c_void_p, ctypes.POINTER(_Uint8Array), ctypes.POINTER(_MessageInfo),
            ctypes.c_void_p]
        _LIBS = (rcl, rcutils)
    return _LIBS


class VerifiedSubscription(Waitable):
    """Subscribe ``topic``; ``callback(msg, publisher_gid: bytes)`` for every message.

    Add it with ``node.add_waitable``; :meth:`destroy` before the node is destroyed.
    """

    def __init__(self, node, msg_type, topic: str, callback, qos: QoSProfile, *,
                 event_callbacks: SubscriptionEventCallbacks | None = None) -> None:
        super().__init__(node.default_callback_group)
        self._rcl, self._rcutils = _libs()
        self.msg_type = msg_type
        self.callback = callback
        check_is_valid_msg_type(msg_type)   # imports the type support, as create_subscription
        with node.handle:
            self.handle = _rclpy.Subscription(node.handle, msg_type, topic,
                                              qos.get_c_qos_profile())
        self._buffer = _Uint8Array()
        allocator = self._rcutils.rcutils_get_default_allocator()
        if self._rcutils.rcutils_uint8_array_init(ctypes.byref(self._buffer), _BUFFER,
                                                  ctypes.byref(allocator)) != 0:
            raise FdaError('cannot allocate the serialized-message buffer')
        self._info = _MessageInfo()
        self._index = None
        callbacks = event_callbacks or SubscriptionEventCallbacks(use_default_callbacks=False)
        self.event_handlers = callbacks.create_event_handlers(
            node.default_callback_group, self.handle, topic)
        for handler in self.event_handlers:
            node.add_waitable(handler)
        self.topic_name = self.handle.get_topic_name()
        self.taken = 0

    def get_publisher_count(self) -> int:
        return self.handle.get_publisher_count()

    # -- Waitable ---------------------------------------------------------------------------
    def get_num_entities(self) -> NumberOfEntities:
        return NumberOfEntities(num_subs=1)

    def add_to_wait_set(self, wait_set) -> None:
        self._index = wait_set.add_subscription(self.handle)

    def is_ready(self, wait_set) -> bool:
        return self._index is not None and wait_set.is_ready('subscription', self._index)

    def take_data(self):
        with self.handle:
            ret = self._rcl.rcl_take_serialized_message(
                self.handle.pointer, ctypes.byref(self._buffer), ctypes.byref(self._info), None)
        if ret == _TAKE_FAILED:
            return None
        if ret != 0:
            raise FdaError(f'rcl_take_serialized_message on {self.topic_name} failed ({ret})')
        raw = ctypes.string_at(self._buffer.buffer, self._buffer.buffer_length)
        self.taken += 1
        return deserialize_message(raw, self.msg_type), bytes(self._info.publisher_gid.data)

    async def execute(self, taken_data) -> None:
        if taken_data is not None:
            self.callback(*taken_data)

    def destroy(self) -> None:
        for handler in self.event_handlers:
            handler.destroy()
        self.event_handlers = []
        if self._buffer.buffer:
            self._rcutils.rcutils_uint8_array_fini(ctypes.byref(self._buffer))
        self.handle.destroy_when_not_in_use()


def node_of_gid(node, topic: str):
    """A look-up for ``CommandSources`` (fda_plant.safety): the fully qualified node name of
    the publisher of ``topic`` with a given endpoint gid, or None if the graph does not know it
    (or not yet its node's name)."""
    def lookup(gid: bytes):
        for info in node.get_publishers_info_by_topic(topic):
            if bytes(info.endpoint_gid[:_GID_SIZE]) == gid:
                name = info.node_name
                if not name or name.startswith('_NODE_NAME_UNKNOWN'):
                    return None
                ns = info.node_namespace.rstrip('/')
                return f'{ns}/{name}'
        return None
    return lookup


def qualified_node_name(node, name: str) -> str:
    """``name`` (a node's name relative to ``node``'s namespace, or absolute) fully qualified;
    empty stays empty (any publisher)."""
    if name and not name.startswith('/'):
        return node.get_namespace().rstrip('/') + '/' + name
    return name
