"""The robot server: speaks the labeller protocol (`components.learning.labeller_protocol`) over HTTP and
hands each push to an executor, one at a time (one robot, one object).

What it guarantees, whatever the executor:
* only clients presenting the shared token are served (compared in constant time);
* a push outside the configured bounds is answered `out_of_bounds` and never reaches the executor;
* a label is in the store before it is answered, so a retried request is answered from the store
  and the object is not pushed twice; an executor's `TryAgain` is retried after a pause, up to a
  limit; an executor's crash becomes a `failed` label with its reason, never a dead server;
* an executor's measurement that is not a finite pose is answered `invalid_measurement`;
* one thread calls the executor, for every request (one robot, one object); on SIGTERM or SIGINT
  the push in progress finishes and is stored, the rest of its batch is answered `shutting_down`
  (the learner asks again once the server is back: the stored labels are replayed), and the
  process exits with no executor call left running;
* every error reply, the framework's own (404, 405, a body that does not parse) included, is an
  `ErrorReply`, and an executor's failure outside a push (its `reset`) is `executor_failed`, which
  a learner does not ask again.
"""

from __future__ import annotations

import asyncio
import errno
import hmac
import logging
import queue
import signal
import socket
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from types import FrameType
from typing import Any

import uvicorn  # imported before any user module is loaded (orchestration.robot.executors)
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from components import push as push_mod
from components.errors import UserError
from components.learning.labeller_protocol import (
    AUTH_SCHEME,
    BAD_REQUEST,
    CONFLICT,
    EXECUTOR_FAILED,
    FAILED,
    INTERNAL,
    INVALID_MEASUREMENT,
    NOT_FOUND,
    NOT_SUPPORTED,
    OK,
    OUT_OF_BOUNDS,
    SHUTTING_DOWN,
    UNAUTHORIZED,
    ErrorReply,
    LabelReply,
    LabelRequest,
    Measurement,
    Pose,
    PushBoundsInfo,
    PushCommand,
    PushFailed,
    PushLabel,
    PushOrder,
    ResetReply,
    ResetRequest,
    ServerInfo,
    TryAgain,
)
from orchestration.robot.executors import can_reset, describe
from orchestration.robot.store import LabelStore, PushConflictError

log = logging.getLogger("activepusher.robot")
LOOPBACK = ("127.0.0.1", "localhost", "::1")
ROUTES = "GET /v1/info, POST /v1/label, POST /v1/reset"
# bytes: a full batch (LabelRequest's 1000 pushes) is about 150 kB; a larger body is refused as it arrives, so
# a client cannot make the server hold an unbounded one in memory
MAX_BODY = 4 * 2**20
# s the answers of a stopping server get to be written once its executor is idle; a client still holding a
# connection after that (a body never sent) is not waited for
REPLY_GRACE = 5.0


def _error(status: int, code: str, message: str) -> JSONResponse:
    return JSONResponse(ErrorReply(error=code, message=message).model_dump(), status_code=status)


class _Gate:
    """ASGI middleware in front of every route: the token checked (in constant time) before any
    of the body is read, then the body read whole, refused (413 `bad_request`) beyond MAX_BODY
    whether or not it declares its length, and handed to the app. Plain ASGI rather than a
    framework middleware, so that a client leaving mid-body simply ends its request."""

    def __init__(self, app: Any, token: str) -> None:
        self.app = app
        self.expected = f"{AUTH_SCHEME} {token}".encode()

    async def __call__(self, scope: dict[str, Any], receive: Callable[[], Any], send: Callable[..., Any]) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = dict(scope["headers"])
        got = headers.get(b"authorization", b"")
        if not hmac.compare_digest(got, self.expected):
            why = "no token presented" if not got else "wrong token"
            reply = _error(401, UNAUTHORIZED, f"{why}: send 'Authorization: {AUTH_SCHEME} TOKEN' with the server's token")
            return await reply(scope, receive, send)
        body, more = b"", True
        declared = headers.get(b"content-length", b"0")
        too_big = not declared.isdigit() or int(declared) > MAX_BODY
        while more and not too_big:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return None
            body += message.get("body", b"")
            more = message.get("more_body", False)
            too_big = len(body) > MAX_BODY
        if too_big:
            reply = _error(413, BAD_REQUEST, f"the request body is over {MAX_BODY} bytes (a batch of "
                                             "LabelRequest's 1000 pushes is about 150 kB)")
            return await reply(scope, receive, send)
        delivered = False

        async def replay() -> dict[str, Any]:
            nonlocal delivered
            if delivered:
                return await receive()  # after the body: the disconnect, when it comes
            delivered = True
            return {"type": "http.request", "body": body, "more_body": False}

        return await self.app(scope, replay, send)


class ServerStopping(Exception):  # noqa: N818 - a state, not a fault
    """The server was told to stop: the batch's remaining pushes are not executed."""


class ExecutorFailed(Exception):  # noqa: N818 - wraps the user's exception
    """The executor raised outside a push (its reset)."""


class _ExecutorThread:
    """The one thread that calls the executor. A daemon, so that a second Ctrl-C can end the
    process even while a push hangs; a first one lets the push in progress finish (`finish`)."""

    def __init__(self) -> None:
        self._jobs: queue.SimpleQueue[tuple[Future[Any], Callable[..., Any], tuple[Any, ...]] | None] = queue.SimpleQueue()
        self._finished = False
        self._lock = threading.Lock()  # no job queued behind the last one, where nothing would ever run it
        self._thread = threading.Thread(target=self._run, name="robot-executor", daemon=True)
        self._thread.start()

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        fut: Future[Any] = Future()
        with self._lock:
            if self._finished:
                fut.set_exception(ServerStopping("the server is stopping; ask again once it is back"))
            else:
                self._jobs.put((fut, fn, args))
        return fut

    def _run(self) -> None:
        while (job := self._jobs.get()) is not None:
            fut, fn, args = job
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                fut.set_result(fn(*args))
            except BaseException as e:  # noqa: BLE001 - handed to the request that asked
                fut.set_exception(e)

    def finish(self) -> None:
        """Let the jobs queued so far run (a stopping service answers them at once), then end."""
        with self._lock:
            self._finished = True
            self._jobs.put(None)

    def busy(self) -> bool:
        return self._thread.is_alive()


class RobotService:
    """The protocol's behaviour, apart from HTTP: bounds, store, executor, retries."""

    def __init__(self, executor: Any, store: LabelStore, bounds: push_mod.PushBounds, executor_name: str,
                 object_name: str | None = None, retries: int = 2, retry_pause: float = 1.0) -> None:
        self.executor = executor
        self.store = store
        self.bounds = bounds
        self.retries = retries
        self.retry_pause = retry_pause
        self.stopping = threading.Event()
        self.thread = _ExecutorThread()
        self.info = ServerInfo(executor=executor_name, object=object_name, can_reset=can_reset(executor),
                               push_bounds=PushBoundsInfo(offset_max=bounds.offset_max, distance_max=bounds.distance_max))

    def stop(self) -> None:
        """No executor call starts from now on; the one in progress finishes."""
        self.stopping.set()

    async def run(self, fn: Callable[..., Any], *args: Any) -> Any:
        """`fn(*args)` on the executor thread, awaited without holding the event loop."""
        return await asyncio.wrap_future(self.thread.submit(fn, *args))

    def label(self, req: LabelRequest) -> LabelReply:
        stored = [self.store.get(req.run, order) for order in req.pushes]  # a conflict refuses the batch before any push
        labels: list[PushLabel] = []
        for order, known in zip(req.pushes, stored):
            if self.stopping.is_set():
                raise ServerStopping(f"the server is stopping: {len(labels)} of the batch's {len(req.pushes)} pushes "
                                     "were labelled and stored; ask again once it is back")
            labels.append(self._one(req.run, order, known))
        return LabelReply(labels=labels)

    def _one(self, run: str, order: PushOrder, stored: PushLabel | None) -> PushLabel:
        if stored is not None:
            return stored.model_copy(update={"replayed": True})
        try:
            push_mod.validate(order.u(), self.bounds)
        except push_mod.InvalidPushError as e:
            label = PushLabel(push_id=order.push_id, attempt=order.attempt, status=OUT_OF_BOUNDS,
                              reason=f"{tuple(order.u().tolist())} is outside this server's push bounds: "
                                     f"{str(e).split(': ', 1)[-1]}")
        else:
            self.store.started(run, order)
            label = self._execute(order)
        self.store.put(run, order, label)
        log.info("%s push %d %s (attempt %d): %s%s", run, order.push_id, tuple(round(v, 4) for v in order.u().tolist()),
                 order.attempt, label.status, f" ({label.reason})" if label.reason else "")
        return label

    def _execute(self, order: PushOrder) -> PushLabel:
        cmd = PushCommand(push_id=order.push_id, side=order.side, offset=order.offset, distance=order.distance,
                          start_hint=order.start)
        base = {"push_id": order.push_id, "attempt": order.attempt}
        for k in range(self.retries + 1):
            try:
                m = Measurement.coerce(self.executor.push(cmd))
            except TryAgain as e:
                if k == self.retries:
                    return PushLabel(**base, status=FAILED, reason=f"the executor was not ready after "
                                     f"{self.retries + 1} tries: {e}")
                if self.stopping.wait(self.retry_pause * 2**k):  # nothing moved: no label, asked again later
                    raise ServerStopping("the server is stopping; its executor was not ready for push "
                                         f"{order.push_id}: ask again once it is back") from None
                continue
            except PushFailed as e:
                return PushLabel(**base, status=e.status, reason=e.reason)
            except (Exception, SystemExit) as e:  # noqa: BLE001 - a faulty executor (or its SDK's sys.exit) fails its push, not the server
                log.exception("the executor raised on push %d", order.push_id)
                return PushLabel(**base, status=FAILED, reason=f"the executor raised {describe(e)}")
            start = m.start if m.start is not None and m.start.finite else None
            end = m.end if m.end is not None and m.end.finite else None
            if m.status == OK and (start is None or end is None):
                return PushLabel(**base, status=INVALID_MEASUREMENT, start=start, end=end,
                                 reason=f"the executor measured no finite pose (start {m.start}, end {m.end})")
            return PushLabel(**base, status=m.status, start=start, end=end, reason=m.reason)
        raise AssertionError("unreachable")

    def reset(self, req: ResetRequest) -> ResetReply:
        if self.stopping.is_set():
            raise ServerStopping("the server is stopping; ask again once it is back")
        try:
            pose = self.executor.reset(req.pose)
            return ResetReply(pose=pose if isinstance(pose, Pose) else Pose.of(pose))
        except UserError:
            raise
        except (Exception, SystemExit) as e:  # noqa: BLE001 - the user's reset: its failure is the reply, not a dead server
            log.exception("the executor's reset raised")
            raise ExecutorFailed(f"the executor's reset raised {describe(e)}") from None


def build_app(service: RobotService, token: str) -> FastAPI:
    """The HTTP face of `service`: token check, routes, and every error as an `ErrorReply`."""
    app = FastAPI(title="ActivePusher robot labeller", version=service.info.protocol, docs_url=None, redoc_url=None,
                  openapi_url=None)
    app.add_middleware(_Gate, token=token)

    @app.exception_handler(RequestValidationError)
    async def _bad_request(request: Request, exc: RequestValidationError) -> JSONResponse:
        first = exc.errors()[0] if exc.errors() else {}
        where = ".".join(str(p) for p in first.get("loc", ()))
        return _error(400, BAD_REQUEST, f"{where}: {first.get('msg', 'invalid request')}")

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code in (404, 405):
            return _error(exc.status_code, NOT_FOUND, f"{request.method} {request.url.path}: "
                          f"{'no such route' if exc.status_code == 404 else 'method not allowed'}; this server answers "
                          f"{ROUTES}")
        return _error(exc.status_code, BAD_REQUEST, str(exc.detail))

    async def answer(fn: Callable[..., Any], req: Any) -> Any:
        try:
            return await service.run(fn, req)
        except ServerStopping as e:
            return _error(503, SHUTTING_DOWN, str(e))
        except PushConflictError as e:
            return _error(409, CONFLICT, str(e))
        except ExecutorFailed as e:
            return _error(502, EXECUTOR_FAILED, str(e))
        except UserError as e:
            return _error(400, BAD_REQUEST, str(e))
        except Exception as e:  # noqa: BLE001 - the server's own fault: still a protocol reply
            log.exception("internal error")
            return _error(500, INTERNAL, f"the robot server failed: {type(e).__name__}: {e}")

    @app.get("/v1/info")
    async def info() -> ServerInfo:
        return service.info

    @app.post("/v1/label")
    async def label(req: LabelRequest) -> Any:
        return await answer(service.label, req)

    @app.post("/v1/reset")
    async def reset(req: ResetRequest) -> Any:
        if not service.info.can_reset:
            return _error(501, NOT_SUPPORTED, f"the executor {service.info.executor} cannot reset the object "
                                              "(it defines no reset(pose) method)")
        return await answer(service.reset, req)

    return app


def bind(host: str, port: int) -> socket.socket:
    """A listening socket (port 0: a free one), checked before anything else is made: an address
    that does not resolve, is not this machine's, or a port in use is one line naming the flag.
    SO_REUSEADDR so a restarted server gets its port back."""
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM,
                                                             flags=socket.AI_PASSIVE)[0]
    except (socket.gaierror, UnicodeError) as e:
        raise UserError(f"--host {host}: cannot resolve it ({getattr(e, 'strerror', None) or e})") from None
    sock = socket.socket(family, kind, proto)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(address)
        sock.listen(64)
    except OSError as e:
        sock.close()
        if e.errno == errno.EADDRINUSE:
            raise UserError(f"--port {port}: already in use on {host} (another server? pick another --port, "
                            "or 0 for any free one)") from None
        if e.errno == errno.EADDRNOTAVAIL:
            raise UserError(f"--host {host}: not an address of this machine ({e.strerror})") from None
        raise UserError(f"--host {host} --port {port}: cannot listen there ({e.strerror or e})") from None
    return sock


def serve(app: FastAPI, sock: socket.socket, service: RobotService, on_stop: Callable[[str], None]) -> str:
    """Serve until SIGINT or SIGTERM; returns the signal's name once the executor thread is idle
    and the answers were written (a connection still open REPLY_GRACE s later is dropped, so a
    stalled client cannot hold the server up). A first signal stops new pushes (the one in
    progress finishes); a second returns at once (the process then ends as if killed: a push in progress
    has no label and is executed again when asked). HTTP runs on its own (daemon) thread so that
    the signals stay this (the main) thread's: no handler of uvicorn's, no signal re-raised into
    the rest of the process after it returns, no request task cancelled under a reply."""
    config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off",
                            timeout_graceful_shutdown=None)
    server = uvicorn.Server(config)
    http = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, name="robot-http", daemon=True)
    got: list[str] = []

    def on_signal(sig: int, frame: FrameType | None) -> None:
        got.append(signal.Signals(sig).name)
        if len(got) == 1:
            service.stop()
            on_stop(got[0])
        server.should_exit = True

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        http.start()
        while http.is_alive() and not got:
            http.join(0.2)
        service.stop()
        service.thread.finish()  # the push in progress ends, later jobs answer shutting_down
        _until(lambda: not service.thread.busy() or len(got) > 1)
        grace = time.monotonic() + REPLY_GRACE
        _until(lambda: not http.is_alive() or len(got) > 1 or time.monotonic() > grace)
        if http.is_alive():  # a client holds a connection (a body never sent): uvicorn would wait for it forever
            logging.getLogger("uvicorn.error").setLevel(logging.CRITICAL)  # its request, cancelled on purpose
            server.force_exit = True
        if len(got) < 2:
            http.join(REPLY_GRACE)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    return got[0] if got else "the server ended"


def _until(done: Callable[[], bool]) -> None:
    """Poll (the main thread stays free for a second signal) until `done()`."""
    while not done():
        time.sleep(0.1)


def is_loopback(host: str) -> bool:
    return host in LOOPBACK or host.startswith("127.")
