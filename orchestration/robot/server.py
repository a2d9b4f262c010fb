"""The robot server: speaks the labeller protocol (`components.labeller_protocol`) over HTTP and
hands each push to an executor, one at a time (one robot, one object).

What it guarantees, whatever the executor:
* only clients presenting the shared token are served (compared in constant time);
* a push outside the configured bounds is answered `out_of_bounds` and never reaches the executor;
* a label is in the store before it is answered, so a retried request is answered from the store
  and the object is not pushed twice; an executor's `TryAgain` is retried after a pause, up to a
  limit; an executor's crash becomes a `failed` label with its reason, never a dead server;
* an executor's measurement that is not a finite pose is answered `invalid_measurement`.
"""

from __future__ import annotations

import hmac
import logging
import socket
import threading
import time
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from components import push as push_mod
from components.errors import UserError
from components.labeller_protocol import (
    AUTH_SCHEME,
    FAILED,
    INVALID_MEASUREMENT,
    OK,
    OUT_OF_BOUNDS,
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
from orchestration.robot.executors import can_reset
from orchestration.robot.store import LabelStore, PushConflictError

log = logging.getLogger("activepusher.robot")
LOOPBACK = ("127.0.0.1", "localhost", "::1")


def _error(status: int, code: str, message: str) -> JSONResponse:
    return JSONResponse(ErrorReply(error=code, message=message).model_dump(), status_code=status)


class RobotService:
    """The protocol's behaviour, apart from HTTP: bounds, store, executor, retries."""

    def __init__(self, executor: Any, store: LabelStore, bounds: push_mod.PushBounds, executor_name: str,
                 object_name: str | None = None, retries: int = 2, retry_pause: float = 1.0) -> None:
        self.executor = executor
        self.store = store
        self.bounds = bounds
        self.retries = retries
        self.retry_pause = retry_pause
        self.lock = threading.Lock()  # one push at a time: one robot, one object
        self.info = ServerInfo(executor=executor_name, object=object_name, can_reset=can_reset(executor),
                               push_bounds=PushBoundsInfo(offset_max=bounds.offset_max, distance_max=bounds.distance_max))

    def label(self, req: LabelRequest) -> LabelReply:
        with self.lock:
            return LabelReply(labels=[self._one(req.run, order) for order in req.pushes])

    def _one(self, run: str, order: PushOrder) -> PushLabel:
        stored = self.store.get(run, order)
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
                if k < self.retries:
                    time.sleep(self.retry_pause * 2**k)
                    continue
                return PushLabel(**base, status=FAILED, reason=f"the executor was not ready after "
                                 f"{self.retries + 1} tries: {e}")
            except PushFailed as e:
                return PushLabel(**base, status=e.status, reason=e.reason)
            except Exception as e:  # noqa: BLE001 - a faulty executor fails its push, not the server
                log.exception("the executor raised on push %d", order.push_id)
                return PushLabel(**base, status=FAILED, reason=f"the executor raised {type(e).__name__}: {e}")
            start = m.start if m.start is not None and m.start.finite else None
            end = m.end if m.end is not None and m.end.finite else None
            if m.status == OK and (start is None or end is None):
                return PushLabel(**base, status=INVALID_MEASUREMENT, start=start, end=end,
                                 reason=f"the executor measured no finite pose (start {m.start}, end {m.end})")
            return PushLabel(**base, status=m.status, start=start, end=end, reason=m.reason)
        raise AssertionError("unreachable")

    def reset(self, req: ResetRequest) -> ResetReply:
        with self.lock:
            pose = self.executor.reset(req.pose)
        return ResetReply(pose=pose if isinstance(pose, Pose) else Pose.of(pose))


def build_app(service: RobotService, token: str) -> FastAPI:
    """The HTTP face of `service`: token check, routes, and errors as `ErrorReply`."""
    app = FastAPI(title="ActivePusher robot labeller", version=service.info.protocol, docs_url=None, redoc_url=None,
                  openapi_url=None)
    expected = f"{AUTH_SCHEME} {token}".encode()

    @app.middleware("http")
    async def _auth(request: Request, call_next: Any) -> Any:
        got = request.headers.get("authorization", "").encode()
        if not hmac.compare_digest(got, expected):
            why = "no token presented" if not got else "wrong token"
            return _error(401, "unauthorized", f"{why}: send 'Authorization: {AUTH_SCHEME} TOKEN' with the server's token")
        return await call_next(request)

    @app.exception_handler(RequestValidationError)
    async def _bad_request(request: Request, exc: RequestValidationError) -> JSONResponse:
        first = exc.errors()[0] if exc.errors() else {}
        where = ".".join(str(p) for p in first.get("loc", ()))
        return _error(400, "bad_request", f"{where}: {first.get('msg', 'invalid request')}")

    @app.get("/v1/info")
    def info() -> ServerInfo:
        return service.info

    @app.post("/v1/label")
    def label(req: LabelRequest) -> Any:
        try:
            return service.label(req)
        except PushConflictError as e:
            return _error(409, "conflict", str(e))

    @app.post("/v1/reset")
    def reset(req: ResetRequest) -> Any:
        if not service.info.can_reset:
            return _error(501, "not_supported", f"the executor {service.info.executor} cannot reset the object "
                                                "(it defines no reset(pose) method)")
        try:
            return service.reset(req)
        except UserError as e:
            return _error(400, "bad_request", str(e))

    return app


def bind(host: str, port: int) -> socket.socket:
    """A listening socket (port 0: a free one); SO_REUSEADDR so a restarted server gets its port back."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as e:
        sock.close()
        raise UserError(f"cannot listen on {host}:{port}: {e.strerror or e}") from None
    sock.listen(64)
    return sock


def serve(app: FastAPI, sock: socket.socket) -> None:
    """Serve until SIGINT/SIGTERM (uvicorn's handlers: in-flight requests finish first)."""
    import uvicorn

    config = uvicorn.Config(app, log_level="warning", access_log=False, timeout_graceful_shutdown=5)
    uvicorn.Server(config).run(sockets=[sock])


def is_loopback(host: str) -> bool:
    return host in LOOPBACK or host.startswith("127.")
