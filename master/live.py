"""Live serving: the recording's channels streamed over the Foxglove WebSocket protocol while the
run goes, and changes from the clients applied at the next step (foxglove-sdk's server).

- What is sent is what is recorded, at a display rate: :meth:`LiveServer.mirror` wraps the
  recorder's MCAP writer, so every schema and channel written to the file is also advertised
  to the server, with the same schema, encoding and log times, and each channel's newest
  message is sent at most ``rate_hz`` times a second of wall time and of simulated time (the
  recording keeps every one; Lichtblick warns of a topic above 60 Hz of log time), and its
  newest at the end. Nothing here knows what the channels are.
- A channel with a single message so far (a description written once at t = 0) sends it again
  when a client subscribes, so a client that connects late still gets it.
- Parameters (the protocol's getParameters / setParameters): every ``unit.var`` that a
  scenario's events may set (:func:`master.steering.settable`). A set is checked, queued, and
  applied by the run loop before its next base step (observer hook ``changes``); the recorder
  writes it to ``/events``.
- The server's time (capability ``time``) follows the simulated time (at the display rate).
- The port is claimed before the run (a port in use is an error before anything runs), the
  server listens from the loop's first step, when every channel of the recording exists (a
  client then gets them all in its first advertisement; the SDK can drop a subscription that
  follows a later advertisement too closely, so ``/events`` is advertised up front as well,
  while the recording has it from the first change on). A client that connects earlier is
  refused and retries, as Foxglove does. With ``wait_for_viewer`` the clock starts only when
  a client has subscribed (and SETTLE_S more for its other subscriptions).
- Slow clients: the SDK queues BACKLOG messages per client and drops the oldest when a queue
  is full; its control queue (the time, parameter values) is as long, and a client whose
  control queue fills is disconnected. Logging never waits for a client, so a client that
  stalls or never reads neither slows the run nor makes the process grow.
- The server stops when the run ends: after LINGER_S (the last messages go out) the SDK's stop
  waits for every client to take its close frame, which a client that does not read never
  does, so the stop runs in a thread of its own and :meth:`LiveServer.close` waits for it at
  most STOP_WAIT_S: the run's process ends whatever its clients do.
"""

from __future__ import annotations

import queue
import socket
import sys
import threading
import time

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

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata=None
    ) -> int:
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=message_encoding, schema_id=schema_id, metadata=metadata
        )
        self._server.advertise(
            channel_id, topic, message_encoding, self._schemas[schema_id], metadata or {}
        )
        return channel_id

    def add_message(self, channel_id: int, log_time: int, data: bytes, **more) -> None:
        """The writer's (``more``: its publish_time, sequence), and the message offered to the
        server."""
        self._writer.add_message(channel_id, log_time=log_time, data=data, **more)
        self._server.offer(channel_id, 1, bytes(data), log_time + self._writer.time_offset_ns)

    def add_records(self, channel_ids, times, sizes, data) -> None:
        """Many records (the native loop's batches): per channel, its newest one goes to the
        server when the display rate lets it (numpy over the records, Python per channel)."""
        self._writer.add_records(channel_ids, times, sizes, data)
        ids = np.asarray(channel_ids, dtype=np.int64)
        if not len(ids):
            return
        sizes = np.asarray(sizes, dtype=np.int64)
        ends = np.cumsum(sizes)
        channels, newest_back, counts = np.unique(ids[::-1], return_index=True, return_counts=True)
        view = memoryview(data).cast("B")
        for channel_id, back, count in zip(
            channels.tolist(), newest_back.tolist(), counts.tolist()
        ):
            k = len(ids) - 1 - back
            start, end = int(ends[k] - sizes[k]) + MESSAGE_HEAD_SIZE, int(ends[k])
            self._server.offer(
                channel_id,
                count,
                bytes(view[start:end]),
                int(times[k]) + self._writer.time_offset_ns,
            )


class LiveServer(Observer, Manipulator):
    """A Foxglove WebSocket server fed by a run (observer of its stepping loop)."""

    RATE_HZ = 30.0  # the default display rate: messages a second per channel (wall time)
    BACKLOG = 1024  # messages queued per client before the oldest are dropped (the SDK's)
    LINGER_S = 0.3  # after the run, before the server closes: the last messages go out
    STOP_WAIT_S = 1.0  # after that, how long the run waits for the SDK's stop
    SETTLE_S = 0.5  # wait_for_viewer: after the first subscription, for the viewer's others

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8765,
        name: str = "robot-cosim",
        log=None,
        rate_hz: float = RATE_HZ,
        wait_for_viewer: bool = False,
        clock=time.monotonic,
    ):
        import foxglove

        if not rate_hz > 0:
            raise LiveServerError(f"the display rate (--live-rate) must be > 0 Hz, got {rate_hz}")
        self._foxglove = foxglove
        self.name = name
        self.period_s = 1.0 / rate_hz
        self.period_ns = int(NS / rate_hz)
        self.wait_for_viewer = wait_for_viewer
        self.clock = clock
        self.log_line = log or (lambda text: print(text, file=sys.stderr, flush=True))
        self.context = foxglove.Context()
        self._claim = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
        try:
            self._claim.bind((host, port))
        except OSError as exc:
            self._claim.close()
            raise LiveServerError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
        self.host, self.port = host, self._claim.getsockname()[1]
        self.server = None
        self._channels: dict[int, object] = {}
        self._latched: dict[int, tuple[bytes, int]] = {}  # channel -> its first (data, t)
        self._recorded: dict[int, int] = {}  # channel -> messages recorded
        self._due: dict[int, tuple[float, int]] = {}  # channel -> (wall time, log time) from
        # which it may send again
        self._every_message: set[int] = set()  # channels sent in full (/events)
        self._pending: dict[int, tuple[bytes, int]] = {}  # channel -> newest not sent yet
        self._time_due = 0.0
        self._viewer = threading.Event()  # a client has subscribed
        self._stopper: threading.Thread | None = None
        self._stopped = threading.Event()
        self._by_topic: dict[str, object] = {}
        self._requests: queue.SimpleQueue = queue.SimpleQueue()  # changes from clients
        self._resend: queue.SimpleQueue = queue.SimpleQueue()  # topics newly subscribed
        self.targets = {}
        self.values: dict[str, object] = {}
        self.time_offset_ns = 0  # the recording's epoch (log_epoch_ns), for the server's time
        self.received = 0  # changes accepted from clients
        self.closed = False

    def _listen(self) -> None:
        from foxglove.websocket import Capability

        self._claim.close()
        try:
            self.server = self._foxglove.start_server(
                name=self.name,
                host=self.host,
                port=self.port,
                context=self.context,
                capabilities=[Capability.Parameters, Capability.Time],
                server_listener=self,
                message_backlog_size=self.BACKLOG,
            )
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
        if topic == EVENTS_TOPIC:  # every change goes out, not at the display rate
            self._every_message.add(channel_id)

    def _make_channel(self, topic: str, encoding: str, schema, metadata):
        name, schema_encoding, data = schema
        channel = self._foxglove.Channel(
            topic,
            message_encoding=encoding,
            context=self.context,
            schema=self._foxglove.Schema(name=name, encoding=schema_encoding, data=data),
            metadata={k: str(v) for k, v in metadata.items()},
        )
        self._by_topic[topic] = channel
        return channel

    def offer(self, channel_id: int, count: int, newest: bytes, t_ns: int) -> None:
        """``count`` more messages were recorded on a channel, the newest ``newest`` at
        ``t_ns``: it goes out now if the display rate lets it (at most once a period; a
        channel's first message always does), else it waits for the next or the end
        (:meth:`flush`)."""
        self._recorded[channel_id] = self._recorded.get(channel_id, 0) + count
        now = self.clock()
        due, due_ns = self._due.get(channel_id, (now, t_ns))
        if (now < due or t_ns < due_ns) and channel_id not in self._every_message:
            self._pending[channel_id] = (newest, t_ns)
            return
        # the next a period of wall time after this one was due (the rate holds on average
        # when the messages come in windows; late or idle: a period from now), and a period
        # of simulated time after this one (a slowed run: viewers count log times)
        self._due[channel_id] = (
            due + self.period_s if now - due < self.period_s else now + self.period_s,
            t_ns + self.period_ns,
        )
        self._pending.pop(channel_id, None)
        self.log(channel_id, bytes(newest), t_ns)

    def flush(self) -> None:
        """Send each channel's newest message not sent yet (the run's last state)."""
        for channel_id, (data, t_ns) in list(self._pending.items()):
            self.log(channel_id, bytes(data), t_ns)
        self._pending.clear()

    def log(self, channel_id: int, data: bytes, t_ns: int) -> None:
        channel = self._channels.get(channel_id)
        if channel is None:
            return
        if self._recorded.get(channel_id, 1) == 1:  # sent again to a late subscriber
            self._latched[channel_id] = (data, t_ns)
        channel.log(data, log_time=t_ns)

    # ---- the server's listener (called on the server's thread) ------------------------------

    def on_subscribe(self, client, channel) -> None:
        self._resend.put(channel.topic)
        self._viewer.set()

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
                unit, var, value = check_change(self.targets, parameter.name, parameter.get_value())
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
        self._make_channel(
            EVENTS_TOPIC, "cdr", (EVENT_SCHEMA_NAME, "ros2msg", EVENT_SCHEMA.encode()), {}
        )

    def on_loop_start(self, sim) -> None:
        self._listen()
        if not self.wait_for_viewer:
            self.log_line(f"live: listening on {self.url} from t = {sim.t_ns / NS:g} s")
            return
        self.log_line(
            f"live: listening on {self.url}; the clock starts when a viewer "
            "subscribes (Ctrl-C to stop)"
        )
        self._wait(sim, self._viewer)
        self._wait(sim, threading.Event(), self.SETTLE_S)  # its other subscriptions
        self.log_line(f"live: a viewer subscribed; the clock starts at t = {sim.t_ns / NS:g} s")

    @staticmethod
    def _wait(sim, event: threading.Event, timeout_s: float | None = None) -> None:
        """Until ``event`` (or ``timeout_s``), looking at Ctrl-C (sim.stop_requested)."""
        end = None if timeout_s is None else time.monotonic() + timeout_s
        while not event.wait(0.05):
            if sim.stop_requested:
                raise KeyboardInterrupt
            if end is not None and time.monotonic() >= end:
                return

    def changes(self, t_ns: int) -> list:
        """Run thread, before each batch: the clients' changes, and late subscribers' copies."""
        while not self._resend.empty():
            topic = self._resend.get()
            for channel_id, channel in self._channels.items():
                first = self._latched.get(channel_id)
                if (
                    channel.topic() == topic
                    and first is not None
                    and self._recorded.get(channel_id) == 1
                ):
                    channel.log(first[0], log_time=first[1])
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
        now = self.clock()
        if now >= self._time_due and self.server is not None:
            self._time_due = now + self.period_s
            self.server.broadcast_time(t_ns + self.time_offset_ns)

    def on_finish(self, sim, error) -> None:
        self.flush()
        self._stop_soon()

    def _stop_soon(self) -> None:
        """Stop the server in a thread of its own, after LINGER_S (the run goes on closing)."""
        if self._stopper is not None:
            return
        if self.server is None:
            self._claim.close()
            self._stopped.set()
            return

        def stop() -> None:
            time.sleep(self.LINGER_S)
            self.server.stop()  # waits until every client has taken its close frame
            self._stopped.set()

        self._stopper = threading.Thread(target=stop, name="cosim-live-stop", daemon=True)
        self._stopper.start()

    def close(self) -> None:
        """Stop serving; wait for the SDK's stop at most LINGER_S + STOP_WAIT_S (a client that
        does not read never takes its close frame: the process ends without it)."""
        if self.closed:
            return
        self.closed = True
        self._stop_soon()
        if not self._stopped.wait(self.LINGER_S + self.STOP_WAIT_S):
            self.log_line(
                f"live: a viewer did not take the server's close within "
                f"{self.STOP_WAIT_S:g} s (it does not read); not waiting for it"
            )
