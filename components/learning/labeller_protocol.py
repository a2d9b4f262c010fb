"""The labeller protocol: how a learner asks a robot (or a simulator standing in for one) to
execute pushes and tell it what they did, as the project's own pydantic models.

Why HTTP + JSON: a request is a batch of pushes answered once they are executed, a plain
request/reply that needs no broker or streaming; FastAPI, uvicorn and requests already come with
MLflow, so neither side installs anything; and a robot-side implementer in any language can read
and test it with curl. (ZeroMQ would add pyzmq and its own framing for no gain here.)

The wire, version `PROTOCOL` (the README's "Your robot" documents it for implementers):

    GET  /v1/info    → ServerInfo                    what the server executes, its push bounds
    POST /v1/label   LabelRequest → LabelReply        execute (or replay) a batch of pushes
    POST /v1/reset   ResetRequest → ResetReply        put the object back (executors that can)
    any error        → ErrorReply, HTTP 4xx / 5xx     its `error` one of ERROR_CODES (below):
                                                      what went wrong, and whether asking again
                                                      later can help (shutting_down, internal)

Every request carries `Authorization: Bearer TOKEN`. A label is keyed by (run, push_id,
attempt): the server stores it before it answers, so asking again with the same key returns the
stored label (`replayed`) and never pushes twice; a learner that refuses a reply asks again with
the next attempt number. Poses are planar (x, y, θ) in metres and radians in the robot's table
frame; only their relative motion (the effect ΔT in the start frame) is learned from. A pose a
request commands (a push's start, a reset's target: `CommandedPose`) is finite and within
POSITION_MAX m and ANGLE_MAX rad, else the request is a 400 naming the field; a pose a reply
carries is a reading and parses whatever it holds, so that a learner can refuse it with its reason.

This module imports neither ray nor mlflow, nor any web framework: the models are plain
pydantic, usable from a notebook or a robot-side script.
"""

from __future__ import annotations

import math
import os
import secrets
import stat
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, NamedTuple

import numpy as np
from pydantic import ConfigDict, Field, field_validator

from components import paths, se2
from components import push as push_mod
from components.config import ConfigError, StrictModel

PROTOCOL = "activepusher-labeller/1"
AUTH_SCHEME = "Bearer"

# label statuses the protocol itself defines; an executor may report any other failure name
# (the simulator's: fell_off, tipped, unstable, not_settled)
OK = "ok"
OUT_OF_BOUNDS = "out_of_bounds"  # refused by the server, never executed: asking again cannot help
INVALID_MEASUREMENT = "invalid_measurement"  # the executor measured no finite pose: worth asking again
FAILED = "failed"  # the executor could not execute or measure the push (its reason says why)
REFUSED = "refused"  # the learner refused every reply it got for the push (recorded learner-side)

RunName = Annotated[str, Field(min_length=1, max_length=200, pattern=r"^[A-Za-z0-9_.:/=+-]+$")]
# ids and attempts are stored as SQLite integers (signed 64-bit): bounded here, a larger one is a
# malformed request (400), never an overflow deep in the store
MAX_ID = 2**63 - 1
# wire numbers are strict: `true` or "1" is a client's bug to report, not a push to execute on side 1
PushId = Annotated[int, Field(ge=0, le=MAX_ID, strict=True)]
WireInt = Annotated[int, Field(strict=True)]
WireFloat = Annotated[float, Field(strict=True)]  # an integer is still a number (0 for 0.0)
StatusName = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[a-z][a-z0-9_]*$")]


# Wire models carry readings and requests, not settings: a NaN in them must parse so that it is
# answered with its reason (e.g. `out_of_bounds`), unlike a config's (StrictModel refuses NaN).
READINGS = ConfigDict(**{**StrictModel.model_config, "allow_inf_nan": True})


class Pose(StrictModel):
    """A planar pose (x, y, θ) in the table frame. Not-finite values parse (a learner must be
    able to read a bad reply in order to refuse it with its reason) but never pass `finite`."""

    model_config = READINGS

    x: WireFloat
    y: WireFloat
    theta: WireFloat

    @classmethod
    def of(cls, p: Sequence[float] | np.ndarray) -> Pose:
        a = np.asarray(p, dtype=np.float64).reshape(-1)
        if a.shape != (3,):
            raise ValueError(f"a pose is three numbers (x, y, θ), got {a.tolist()}")
        return cls(x=float(a[0]), y=float(a[1]), theta=float(a[2]))

    def array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta], dtype=np.float64)

    @property
    def finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.x, self.y, self.theta))


# A pose a request carries (a push's start hint, a reset's target) is a command an executor acts on,
# not a reading: it must be finite and within these bounds, else the request is a 400 naming the
# field. A table frame's poses lie within metres of its origin, so 10 m is far past any table a robot
# pushes on (350 is millimetres sent as metres); any orientation is an angle within one turn either way,
# so ±2π admits [0, 2π) and (−π, π] alike and refuses degrees sent as radians (90) and 1e300, whose
# float64 holds no angle at all (its spacing there is ~1e284 rad).
POSITION_MAX = 10.0
ANGLE_MAX = 2 * math.pi
Metres = Annotated[float, Field(strict=True, ge=-POSITION_MAX, le=POSITION_MAX)]
Radians = Annotated[float, Field(strict=True, ge=-ANGLE_MAX, le=ANGLE_MAX)]


class CommandedPose(Pose):
    """A pose a request commands (`PushOrder.start`, `ResetRequest.pose`): finite, x and y in
    ±POSITION_MAX m, θ in ±ANGLE_MAX rad (see there)."""

    model_config = StrictModel.model_config

    x: Metres
    y: Metres
    theta: Radians


class PushBoundsInfo(StrictModel):
    """The push parameter limits a server enforces (`components.push.PushBounds`)."""

    offset_max: Annotated[float, Field(ge=0)]
    distance_max: Annotated[float, Field(gt=0)]


class ServerInfo(StrictModel):
    protocol: str = PROTOCOL
    executor: str  # what executes pushes: "sim" or the user's module:Class
    object: str | None = None  # the object it pushes, when the server was told
    push_bounds: PushBoundsInfo
    can_reset: bool  # whether POST /v1/reset works


class PushOrder(StrictModel):
    """One push to execute. `start` is where the dataset recorded the object before this push:
    a simulator replays the push from there; a robot pushes the object as it lies and may ignore
    it. Bounds are checked by the server against its configured bounds, not here, so a push out
    of them is answered `out_of_bounds` with the reason instead of failing the whole batch."""

    model_config = READINGS

    push_id: PushId
    attempt: PushId = 0
    side: WireInt
    offset: WireFloat
    distance: WireFloat
    start: CommandedPose | None = None

    def u(self) -> np.ndarray:
        return np.array([self.side, self.offset, self.distance], dtype=np.float64)


class LabelRequest(StrictModel):
    """A batch of pushes of one learning run (`run` names it; labels are stored per run)."""

    run: RunName
    pushes: Annotated[list[PushOrder], Field(min_length=1, max_length=1000)]

    @field_validator("pushes")
    @classmethod
    def _unique_keys(cls, v: list[PushOrder]) -> list[PushOrder]:
        keys = [(p.push_id, p.attempt) for p in v]
        if len(set(keys)) != len(keys):
            raise ValueError("a batch lists the same (push_id, attempt) twice")
        return v


class PushLabel(StrictModel):
    """What one push did: status `ok` with both poses measured, or a failure with its reason
    (poses where they were measured). `replayed`: answered from the server's store."""

    push_id: PushId
    attempt: PushId = 0
    status: StatusName
    start: Pose | None = None
    end: Pose | None = None
    reason: str = ""
    replayed: bool = False

    @property
    def ok(self) -> bool:
        return self.status == OK


class LabelReply(StrictModel):
    labels: list[PushLabel]  # one per push asked, in the order asked


class ResetRequest(StrictModel):
    """Put the object at `pose` (None: the executor's home pose). A command, not a reading: a pose
    that is not finite or out of a table's range is a bad request, never handed to the robot."""

    pose: CommandedPose | None = None


class ResetReply(StrictModel):
    pose: Pose  # where the object was measured after the reset


class ErrorReply(StrictModel):
    error: str  # a short code: one of ERROR_CODES
    message: str  # one line saying what is wrong


# ErrorReply.error: what went wrong, and whether a learner should ask again
UNAUTHORIZED = "unauthorized"  # 401: no token, or not the server's
BAD_REQUEST = "bad_request"  # 400: not a request of this protocol (parse error, a field out of its range)
NOT_FOUND = "not_found"  # 404 / 405: no such route or method
CONFLICT = "conflict"  # 409: a push id of a run asked again as another push
EXECUTOR_FAILED = "executor_failed"  # 502: the executor raised outside a push (its reset): asking again cannot help
NOT_SUPPORTED = "not_supported"  # 501: the executor has no reset
SHUTTING_DOWN = "shutting_down"  # 503: the server is stopping; the labels it finished are stored, ask again later
INTERNAL = "internal"  # 500: the server's own fault
ERROR_CODES = (UNAUTHORIZED, BAD_REQUEST, NOT_FOUND, CONFLICT, EXECUTOR_FAILED, NOT_SUPPORTED, SHUTTING_DOWN, INTERNAL)


# ---- what an executor sees and returns -------------------------------------------------------

class PushCommand(StrictModel):
    """The push an executor is asked to execute, already checked against the server's bounds."""

    push_id: int
    side: int
    offset: float
    distance: float
    start_hint: Pose | None = None  # PushOrder.start

    def u(self) -> np.ndarray:
        return np.array([self.side, self.offset, self.distance], dtype=np.float64)

    def rod_path(self, start_pose: Sequence[float] | np.ndarray, size_xy: Sequence[float], pusher_radius: float,
                 clearance: float) -> RodPath:
        """Where a rod of `pusher_radius` goes for this push on an object measured at `start_pose`
        (table frame): it starts `clearance` outside the face, touches it at the contact point and
        ends `distance` past it, moving along the face's inward normal (the simulator's geometry,
        `components.push`)."""
        u = self.u()
        size = np.asarray(size_xy, dtype=np.float64)
        inward = push_mod.push_direction(np.asarray(u[0]))
        touch = push_mod.contact_point(u, size) - inward * pusher_radius  # rod centre at first contact
        pts = np.stack([touch - inward * clearance, touch, touch + inward * u[2]])
        pose = np.asarray(start_pose, dtype=np.float64)
        table = se2.transform_points(pose, pts)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        return RodPath(start=table[0], contact=table[1], end=table[2],
                       direction=np.array([c * inward[0] - s * inward[1], s * inward[0] + c * inward[1]]))


class RodPath(NamedTuple):
    """A push's rod-centre waypoints (x, y) in the table frame and its unit push direction."""

    start: np.ndarray
    contact: np.ndarray
    end: np.ndarray
    direction: np.ndarray


class Measurement(StrictModel):
    """An executor's answer: the object's pose measured before the push and after it came to
    rest, and how the push ended (`ok`, or a failure name such as `fell_off`, with a reason)."""

    start: Pose | None
    end: Pose | None
    status: StatusName = OK
    reason: str = ""

    @classmethod
    def coerce(cls, value: Any) -> Measurement:
        """An executor may return a Measurement, or a (start, end) pair of three numbers each."""
        if isinstance(value, Measurement):
            return value
        if isinstance(value, tuple | list) and len(value) == 2:
            return cls(start=Pose.of(value[0]), end=Pose.of(value[1]))
        raise TypeError(f"an executor's push must return a Measurement or a (start, end) pair of poses, "
                        f"got {type(value).__name__}")


class PushFailed(Exception):  # noqa: N818 - raised by user executors, named for what happened
    """Raised by an executor whose push could not be executed or measured (the arm faulted,
    the camera lost the object): the push is labelled `status` with `reason` and not retried."""

    def __init__(self, reason: str, status: str = FAILED) -> None:
        super().__init__(reason)
        self.status = status
        self.reason = reason


class TryAgain(Exception):  # noqa: N818 - raised by user executors, named for what they want
    """Raised by an executor before it touched the object (the camera had no fix yet, the arm
    was not ready): the server waits and calls it again, up to its retry limit."""


# ---- the shared token ------------------------------------------------------------------------

TOKEN_MIN = 16  # characters: a token is a password to the robot, not a label


def read_token(path: str | Path) -> str:
    """The token in `path` (its first line, stripped); ConfigError naming the file otherwise.

    A token file that other users may read is refused, not warned about: the token is the only
    thing that lets a process move the robot, a warning scrolls past in a log, and the fix is one
    `chmod 600` (ssh refuses a private key on the same grounds)."""
    p = Path(path)
    if not str(path).strip():
        raise ConfigError("token file: the path is empty; give the token file's path")
    try:
        st = p.stat()
        if not stat.S_ISREG(st.st_mode):  # a folder, or a pipe that would block the read
            raise ConfigError(f"token file {p}: is {'a folder' if stat.S_ISDIR(st.st_mode) else 'not a regular file'}, "
                              "not a token file")
        raw = p.read_bytes()
    except OSError as e:
        raise ConfigError(f"token file {p}: cannot read it ({e.strerror or e})") from None
    if os.name == "posix" and st.st_mode & 0o077:
        raise ConfigError(f"token file {p}: other users may read it (mode {st.st_mode & 0o777:o}); "
                          f"run `chmod 600 {p}` and start again")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"token file {p}: is not UTF-8 text (not a token file?)") from None
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    token = lines[0] if lines else ""
    if len(token) < TOKEN_MIN or not all("!" <= c <= "~" for c in token):
        raise ConfigError(f"token file {p}: holds no token (its first line must be at least {TOKEN_MIN} "
                          "visible ASCII characters, no spaces)")
    return token


def check_token_file(path: str | Path) -> None:
    """Before anything is written: the token file reads, or it can be created where it is named."""
    p = Path(path)
    try:
        if p.exists() or p.is_symlink():
            read_token(path)
        else:
            paths.check_output(path, "token file", folder=False)  # as typed: '' and a trailing / keep their meaning
    except OSError as e:  # a name too long, a folder that cannot be searched
        raise ConfigError(f"token file {p}: cannot use it ({e.strerror or e})") from None


def ensure_token(path: str | Path) -> tuple[str, bool]:
    """The token in `path`, creating a random one there (mode 0600) if the file does not exist;
    returns (token, created)."""
    p = Path(path)
    if p.exists() or p.is_symlink():
        return read_token(p), False
    check_token_file(p)
    p.parent.mkdir(parents=True, exist_ok=True)
    token = secrets.token_urlsafe(32)
    fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(token + "\n")
    return token, True
