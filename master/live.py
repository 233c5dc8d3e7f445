"""Live serving: the recording's channels streamed over the Foxglove WebSocket protocol while the
run goes, and changes from the clients applied at the next step (foxglove-sdk's server).

- What is sent is what is recorded: :meth:`LiveServer.mirror` wraps the recorder's MCAP writer,
  so every schema, channel and message written to the file is also advertised and logged to the
  server, with the same schema, encoding and log time. Nothing here knows what the channels are.
- A channel with a single message so far (a description written once at t = 0) sends it again
  when a client subscribes, so a client that connects late still gets it.
- Parameters (the protocol's getParameters / setParameters): every ``unit.var`` that a
  scenario's events may set (:func:`master.steering.settable`). A set is checked, queued, and
  applied by the run loop before its next base step (observer hook ``changes``); the recorder
  writes it to ``/events``.
- The server's time (capability ``time``) follows the simulated time, so a client's clock is
  the run's.
- The port is claimed before the run (a port in use is an error before anything runs), the
  server listens from the loop's first step, when every channel of the recording exists (a
  client then gets them all in its first advertisement; the SDK can drop a subscription that
  follows a later advertisement too closely, so ``/events`` is advertised up front as well,
  while the recording has it from the first change on), and
  stops when the run ends. A client that connects earlier is refused and retries, as
  Foxglove does.
"""

from __future__ import annotations

import queue
import socket
import sys

import numpy as np

from master.manipulator import Manipulator
from master.mcap_writer import MESSAGE_HEAD_SIZE
from master.observer import Observer
from master.steering import EVENT_SCHEMA, EVENT_SCHEMA_NAME, EVENTS_TOPIC, check_change, settable

NS = 1_000_000_000


class LiveServerError(RuntimeError):
    """The server cannot start (port in use, bad host)."""


class _MirroredWriter:
    """An MCAP writer whose schemas, channels and messages also go to a :class:`LiveServer`."""

    def __init__(self, writer, server: "LiveServer"):
        self._writer, self._server = writer, server
        self._schemas: dict[int, tuple[str, str, bytes]] = {}

    def __getattr__(self, name):  # add_metadata, add_attachment, finish, abandon ...
        return getattr(self._writer, name)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = self._writer.register_schema(name=name, encoding=encoding, data=data)
        self._schemas[schema_id] = (name, encoding, data)
        return schema_id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata=None) -> int:
        channel_id = self._writer.register_channel(topic=topic,
                                                   message_encoding=message_encoding,
                                                   schema_id=schema_id, metadata=metadata)
        self._server.advertise(channel_id, topic, message_encoding, self._schemas[schema_id],
                               metadata or {})
        return channel_id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int | None = None) -> None:
        self._writer.add_message(channel_id, log_time=log_time, data=data,
                                 publish_time=publish_time, sequence=sequence)
        self._server.log(channel_id, bytes(data), log_time + self._writer.time_offset_ns)

    def add_records(self, channel_ids, times, sizes, data) -> None:
        self._writer.add_records(channel_ids, times, sizes, data)
        view = memoryview(data).cast("B")
        ends = np.cumsum(np.asarray(sizes, dtype=np.int64)).tolist()
        start = 0
        offset = self._writer.time_offset_ns
        for channel_id, t_ns, end in zip(np.asarray(channel_ids).tolist(),
                                         (np.asarray(times) + offset).tolist(), ends):
            self._server.log(channel_id, bytes(view[start + MESSAGE_HEAD_SIZE:end]), t_ns)
            start = end


class LiveServer(Observer, Manipulator):
    """A Foxglove WebSocket server fed by a run (observer of its stepping loop)."""

    TIME_EVERY_NS = 10_000_000  # the server's time is broadcast every 10 ms simulated
    BACKLOG = 1 << 14  # messages buffered per client before the oldest are dropped
    LINGER_S = 0.3  # after the run, before the server closes: the last messages go out
    STOP_WITHIN_S = 2.0  # the server's stop is waited for this long, then abandoned

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, name: str = "robot-cosim",
                 log=None):
        import foxglove

        self._foxglove = foxglove
        self.name = name
        self.log_line = log or (lambda text: print(text, file=sys.stderr, flush=True))
        self.context = foxglove.Context()
        self._claim = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
        try:
            self._claim.bind((host, port))
        except OSError as exc:
            self._claim.close()
            raise LiveServerError(f"cannot serve on {host}:{port}: "
                                  f"{exc.strerror or exc}") from None
        self.host, self.port = host, self._claim.getsockname()[1]
        self.server = None
        self._channels: dict[int, object] = {}
        self._latched: dict[int, tuple[bytes, int, int]] = {}  # channel -> (data, t, count)
        self._by_topic: dict[str, object] = {}
        self._requests: queue.SimpleQueue = queue.SimpleQueue()  # changes from clients
        self._resend: queue.SimpleQueue = queue.SimpleQueue()  # topics newly subscribed
        self.targets = {}
        self.values: dict[str, object] = {}
        self._next_time_ns = 0
        self.time_offset_ns = 0  # the recording's epoch (log_epoch_ns), for the server's time
        self.received = 0  # changes accepted from clients
        self.closed = False

    def _listen(self) -> None:
        from foxglove.websocket import Capability

        self._claim.close()
        try:
            self.server = self._foxglove.start_server(
                name=self.name, host=self.host, port=self.port, context=self.context,
                capabilities=[Capability.Parameters, Capability.Time],
                server_listener=self, message_backlog_size=self.BACKLOG)
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types
            raise LiveServerError(f"cannot serve on {self.host}:{self.port}: {exc}") from None

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    # ---- the channels ---------------------------------------------------------------------

    def mirror(self, writer) -> _MirroredWriter:
        self.time_offset_ns = writer.time_offset_ns
        return _MirroredWriter(writer, self)

    def advertise(self, channel_id: int, topic: str, encoding: str, schema, metadata) -> None:
        channel = self._by_topic.get(topic)  # made up front (/events)
        if channel is None:
            channel = self._make_channel(topic, encoding, schema, metadata)
        self._channels[channel_id] = channel

    def _make_channel(self, topic: str, encoding: str, schema, metadata):
        name, schema_encoding, data = schema
        channel = self._foxglove.Channel(
            topic, message_encoding=encoding, context=self.context,
            schema=self._foxglove.Schema(name=name, encoding=schema_encoding, data=data),
            metadata={k: str(v) for k, v in metadata.items()})
        self._by_topic[topic] = channel
        return channel

    def log(self, channel_id: int, data: bytes, t_ns: int) -> None:
        channel = self._channels.get(channel_id)
        if channel is None:
            return
        seen = self._latched.get(channel_id)
        self._latched[channel_id] = (data, t_ns, (seen[2] if seen else 0) + 1)
        channel.log(data, log_time=t_ns)

    # ---- the server's listener (called on the server's thread) ------------------------------

    def on_subscribe(self, client, channel) -> None:
        self._resend.put(channel.topic)

    def on_unsubscribe(self, client, channel) -> None:
        pass

    def on_client_advertise(self, client, channel) -> None:
        pass

    def on_client_unadvertise(self, client, client_channel_id) -> None:
        pass

    def on_message_data(self, client, client_channel_id, data) -> None:
        pass

    def on_parameters_subscribe(self, param_names) -> None:
        pass

    def on_parameters_unsubscribe(self, param_names) -> None:
        pass

    def on_get_parameters(self, client, param_names, request_id=None):
        names = param_names or list(self.targets)
        return [self._parameter(n) for n in names if n in self.targets]

    def on_set_parameters(self, client, parameters, request_id=None):
        for parameter in parameters:
            try:
                unit, var, value = check_change(self.targets, parameter.name,
                                                parameter.get_value())
            except ValueError as exc:
                self.log_line(f"live: refused: {exc}")
                continue
            self.values[parameter.name] = value
            self._requests.put((unit, var, value))
            self.received += 1
        return [self._parameter(p.name) for p in parameters if p.name in self.targets]

    def _parameter(self, name: str):
        return self._foxglove.Parameter(name, value=self.values[name])

    # ---- observer of the run ----------------------------------------------------------------

    def on_start(self, sim) -> None:
        self.targets = settable(sim.system)
        self.values = {name: item.start for name, item in self.targets.items()}
        self._make_channel(EVENTS_TOPIC, "cdr", (EVENT_SCHEMA_NAME, "ros2msg",
                                                 EVENT_SCHEMA.encode()), {})

    def on_loop_start(self, sim) -> None:
        self._listen()
        self.log_line(f"live: listening on {self.url} from t = {sim.t_ns / NS:g} s")

    def changes(self, t_ns: int) -> list:
        """Run thread, before each batch: the clients' changes, and late subscribers' copies."""
        while not self._resend.empty():
            topic = self._resend.get()
            for channel_id, channel in self._channels.items():
                seen = self._latched.get(channel_id)
                if channel.topic() == topic and seen is not None and seen[2] == 1:
                    channel.log(seen[0], log_time=seen[1])
        out = []
        while not self._requests.empty():
            out.append(self._requests.get())
        return out

    def on_change(self, t_ns: int, unit: str, var: str, value) -> None:
        name = f"{unit}.{var}"
        if name in self.values:
            self.values[name] = value
            if self.server is not None:
                self.server.publish_parameter_values([self._parameter(name)])

    def on_output(self, unit, t_ns, outputs) -> None:
        pass

    def on_progress(self, t_ns: int) -> None:
        if t_ns >= self._next_time_ns and self.server is not None:
            self._next_time_ns = t_ns + self.TIME_EVERY_NS
            self.server.broadcast_time(t_ns + self.time_offset_ns)

    def on_finish(self, sim, error) -> None:
        self.close()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.server is None:
            self._claim.close()
            return
        import threading
        import time

        time.sleep(self.LINGER_S)
        # the SDK's stop waits for every client to take what is queued for it: a client that
        # stopped reading would hold it, and the process, for ever
        stopper = threading.Thread(target=self.server.stop, name="live-stop", daemon=True)
        stopper.start()
        stopper.join(self.STOP_WITHIN_S)
        if stopper.is_alive():
            self.log_line(f"live: a client did not take the stream's end within "
                          f"{self.STOP_WITHIN_S:g} s; the server stops without it")
