"""Labels from a robot: the learner's side of the labeller protocol (`learning.labels=remote`).

`RemoteLabeller` is a `components.learning.labellers.Labeller` (pool rows → effects (B, 3)), set
up by `orchestration.execution.remote_labels_config.RemoteLabelsConfig`: each pool push is sent
to a robot server (`activepusher robot serve`) with its push id and the start pose the dataset
recorded, and the server's measured start and end poses become ΔT.

What it guarantees:
* every label is appended to a journal (JSON lines, flushed and fsynced) as it arrives, and a
  push already in the journal is never asked again — so a learner that crashes and resumes loses
  no label and asks for nothing twice; the server's own store does the same on its side
  (a retried request is answered from it, not pushed again);
* a server that cannot be reached (down, restarting, the network gone, or stopping and answering
  `shutting_down`) is waited for with one line on stderr and retried with exponential backoff; the
  learner resumes when it answers, and gives up after `give_up_after` seconds, saying so
  (`LabellerUnreachableError`: the labels so far are kept, the same command resumes);
* an `ok` reply whose poses are not finite, or whose displacement is beyond what the push could
  cause (`components.learning.label_checks`), is refused with its reason, and the push is asked again with
  the next attempt number, up to `attempts`; then it is recorded as failed (not trained on), as
  is a push the robot reports failed (fell off, tipped, out of its bounds);
* a wrong or missing token, a server pushing another object, a server that is not a labeller
  (any other web server) or answers outside the protocol, and an executor that failed outside a
  push (its reset), stop the run with one line, never asked again.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Literal, TypeVar

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError

from components import paths
from components.errors import ActivePusherError, UserError
from components.learning.label_checks import effect, label_problem
from components.learning.labeller_protocol import (
    AUTH_SCHEME,
    INTERNAL,
    INVALID_MEASUREMENT,
    OK,
    PROTOCOL,
    REFUSED,
    SHUTTING_DOWN,
    CommandedPose,
    ErrorReply,
    LabelReply,
    LabelRequest,
    Pose,
    PushLabel,
    PushOrder,
    ResetReply,
    ResetRequest,
    ServerInfo,
)
from components.learning.labellers import LiveLabeller
from components.method import Method
from components.outcomes import INVALID_STATUSES
from orchestration.execution.remote_labels_config import RemoteLabelsConfig, check_config, token_for
from orchestration.execution.requests import RemoteCell, identity_text

if TYPE_CHECKING:
    from requests import Response

# the settings' names, as `learn` imports them from here today (the sweep reads remote_labels_config)
__all__ = ["RemoteLabelsConfig", "check_config", "token_for", "RemoteLabeller", "RobotClient", "LabelJournal",
           "JournalEntry", "open_labeller", "for_cell", "for_learn", "LabellerAuthError", "LabellerMismatchError",
           "LabellerProtocolError", "LabellerUnreachableError"]
RETRY_STATUSES = (INVALID_MEASUREMENT,)  # server-side statuses worth asking again (the robot may measure anew)
# error replies that mean "not now": waited out like an unreachable server (up to give_up_after)
RETRY_ERRORS = (SHUTTING_DOWN, INTERNAL)
M = TypeVar("M", bound=BaseModel)


class LabellerAuthError(UserError):
    """The robot server refused our token (or we have none it accepts)."""


class LabellerMismatchError(UserError):
    """The robot server speaks another protocol version or pushes another object."""


class LabellerProtocolError(UserError):
    """The robot server answered something the protocol does not allow (or is not a labeller:
    the URL names another web server), or refused the request for good (a conflict, a failed
    reset): asking again cannot help, the user must look."""


class LabellerUnreachableError(ActivePusherError):
    """The robot server stayed unreachable for `give_up_after` seconds."""


def run_name(identity: str, prefix: str, data: Mapping[str, Any]) -> str:
    """The name a learning run's labels are stored under on the server: its prefix and a digest of
    everything that decides which pushes it asks for (`identity`, as `requests.identity_text`
    writes it), the pool's content included (a dataset collected again at the same path with
    another seed is another run, not a conflict)."""
    h = hashlib.sha256(identity.encode())
    for key in ("pool_u", "pool_start", "pool_push_id"):
        h.update(np.ascontiguousarray(data[key]).tobytes())
    return f"{prefix}/{h.hexdigest()[:12]}"


class RobotClient:
    """HTTP to one robot server, with the token, and waiting out a server that is away."""

    def __init__(self, config: RemoteLabelsConfig, token: str, out: IO[str] | None = None,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        import requests

        self.config = config
        self.url = config.url
        self.out = out or sys.stderr
        self.sleep = sleep
        self.session = requests.Session()
        self.session.headers["Authorization"] = f"{AUTH_SCHEME} {token}"
        self.waits = 0  # outages waited out (a test reads it)

    def info(self) -> ServerInfo:
        return self._reply(ServerInfo, "GET", "/v1/info")

    def label(self, req: LabelRequest) -> LabelReply:
        return self._reply(LabelReply, "POST", "/v1/label", req.model_dump(mode="json"))

    def reset(self, pose: Pose | None = None) -> Pose:
        req = ResetRequest.model_validate({"pose": None if pose is None else pose.model_dump()})
        return self._reply(ResetReply, "POST", "/v1/reset", req.model_dump(mode="json")).pose

    def _reply(self, model: type[M], method: str, path: str, body: dict[str, Any] | None = None) -> M:
        """The reply as the protocol's `model`; anything else is one line naming what is wrong."""
        value = self._request(method, path, body)
        try:
            return model.model_validate(value)
        except ValidationError as e:
            err = e.errors(include_url=False)[0]
            where = ".".join(str(p) for p in err["loc"]) or "(top level)"
            raise LabellerProtocolError(f"robot labeller at {self.url}: {method} {path} answered no {model.__name__} "
                                        f"({where}: {err['msg']}; got {str(value)[:120]})") from None

    def close(self) -> None:
        self.session.close()

    def _request(self, method: str, path: str, body: dict[str, Any] | None = None) -> dict[str, Any]:
        import requests

        delay = self.config.backoff_initial
        away_since: float | None = None
        limit = self.config.give_up_after
        while True:
            why = ""
            try:
                r = self.session.request(method, self.url + path, json=body, timeout=self.config.request_timeout)
            except requests.exceptions.SSLError as e:  # a setting, not an outage: waiting cannot mend it
                raise LabellerProtocolError(f"robot labeller at {self.url}: {method} {path}: the TLS handshake failed "
                                            f"({_short(e)}); `activepusher robot serve` speaks plain http://, so an "
                                            "https:// URL needs a TLS proxy in front of it") from None
            except (requests.ConnectionError, requests.exceptions.ChunkedEncodingError) as e:
                why = f"cannot connect ({_short(e)})"
            except requests.Timeout:
                why = f"no answer within {self.config.request_timeout:g} s"
            except requests.RequestException as e:  # a redirect loop, an undecodable body: not a labeller
                raise LabellerProtocolError(f"robot labeller at {self.url}: {method} {path}: {type(e).__name__}: "
                                            f"{_short(e)}") from None
            else:
                error = _error_reply(r)
                if r.status_code < 400:
                    if away_since is not None:
                        print(f"robot labeller at {self.url}: back after {time.monotonic() - away_since:.1f} s; "
                              "resuming", file=self.out, flush=True)
                    return _json(r, self.url, method, path)
                if error is None:  # not the protocol's error shape: another web server (or a proxy) answers
                    if r.status_code in (502, 503, 504):  # a proxy whose robot server is away: wait for it
                        why = f"HTTP {r.status_code}"
                    else:
                        raise LabellerProtocolError(f"robot labeller at {self.url}: {method} {path} answered HTTP "
                                                    f"{r.status_code} outside the labeller protocol; is {self.url} an "
                                                    "`activepusher robot serve`?")
                elif r.status_code == 401:
                    raise LabellerAuthError(f"robot labeller at {self.url} refused the token: {error.message}")
                elif error.error in RETRY_ERRORS:
                    why = f"{error.error}: {error.message}"
                else:
                    raise LabellerProtocolError(f"robot labeller at {self.url}: {method} {path}: {error.error}: "
                                                f"{error.message}")
            now = time.monotonic()
            if away_since is None:
                away_since = now
                self.waits += 1
                print(f"robot labeller at {self.url} unreachable: {why}; waiting (retrying with backoff up to "
                      f"{self.config.backoff_max:g} s, giving up after {limit:g} s)", file=self.out, flush=True)
            elif now - away_since >= limit:
                raise LabellerUnreachableError(f"robot labeller at {self.url} unreachable for {now - away_since:.1f} s "
                                               f"({why}): giving up (learning.remote.give_up_after = {limit:g} s); "
                                               "the labels received so far are kept: the same command resumes")
            self.sleep(min(delay, max(0.0, away_since + limit - now)))
            delay = min(delay * 2, self.config.backoff_max)


def _short(e: Exception) -> str:
    text = str(e)
    for marker in ("Connection refused", "Name or service not known", "Network is unreachable",
                   "Connection reset", "Remote end closed connection"):
        if marker in text:
            return marker
    return type(e).__name__


def _json(r: Response, url: str, method: str, path: str) -> dict[str, Any]:
    try:
        value = r.json()
    except ValueError:
        raise LabellerProtocolError(f"robot labeller at {url}: {method} {path} answered HTTP {r.status_code} with no "
                                    f"JSON; is {url} an `activepusher robot serve`?") from None
    if not isinstance(value, dict):
        raise LabellerProtocolError(f"robot labeller at {url}: {method} {path} answered a JSON "
                                    f"{type(value).__name__}, not an object of the labeller protocol")
    return value


def _error_reply(r: Response) -> ErrorReply | None:
    """The reply as the protocol's ErrorReply, or None when it is not one."""
    if r.status_code < 400:
        return None
    try:
        return ErrorReply.model_validate(r.json())
    except (ValueError, ValidationError):
        return None


Verdict = Literal["accepted", "refused", "failed"]  # trained on, asked again, recorded and not trained on


class JournalEntry(BaseModel):
    """One label reply as the journal keeps it (one JSON line, its keys in this order)."""

    model_config = ConfigDict(frozen=True)
    push_id: int
    attempt: int
    verdict: Verdict
    status: str  # the server's status, or `refused` for a push whose every attempt was refused
    start: list[float | None] | None  # measured poses; a non-finite value as null
    end: list[float | None] | None
    reason: str
    u: list[float]  # the push (side, offset, distance)
    replayed: bool  # answered from the server's store

    @property
    def settled(self) -> bool:
        """Whether it settles its push (accepted or failed: never asked again)."""
        return self.verdict != "refused"


class LabelJournal:
    """Every label reply this learner received for one run, one JSON line each, in arrival order.

    A push is settled by its first accepted or failed entry (`JournalEntry.settled`). A line cut
    short by a crash is the last one and is ignored (its push is asked again and answered from the
    server's store); a whole line that is not an entry is the journal's damage, named."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)  # its folder is made with the first label, not before
        self.final: dict[int, JournalEntry] = {}
        self.tries: dict[int, int] = {}
        if self.path.is_file():
            for n, line in enumerate(self.path.read_text().splitlines(), 1):
                try:
                    value = json.loads(line)
                except ValueError:
                    continue
                try:
                    entry = JournalEntry.model_validate(value)
                except ValidationError as e:
                    err = e.errors(include_url=False)[0]
                    raise UserError(f"label journal {self.path}, line {n}: not a journal entry "
                                    f"({'.'.join(map(str, err['loc'])) or '(top level)'}: {err['msg']})") from None
                self._note(entry)

    def _note(self, entry: JournalEntry) -> None:
        self.tries[entry.push_id] = max(self.tries.get(entry.push_id, 0), entry.attempt + 1)
        if entry.settled:
            self.final.setdefault(entry.push_id, entry)

    def append(self, entry: JournalEntry) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("a") as f:
            f.write(json.dumps(entry.model_dump(mode="json")) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self._note(entry)


class RemoteLabeller(LiveLabeller):
    """Labels pool rows on a robot server; see the module. `data` holds the pool's pushes,
    recorded start poses and push ids (`pool_u`, `pool_start`, `pool_push_id`); `labelled` and
    `statuses` count the labels delivered (`LiveLabeller`)."""

    what = "remote labelling"

    def __init__(self, client: RobotClient, run: str, data: Mapping[str, Any], size_xy: Any, friction: float,
                 object_name: str, journal: LabelJournal, out: IO[str] | None = None) -> None:
        super().__init__(data["pool_u"], data["pool_start"], data["pool_push_id"])
        self.client = client
        self.config = client.config  # the settings the client reaches the server with: one copy
        self.run = run
        self.size_xy = [float(s) for s in size_xy]
        self.friction = float(friction)
        self.object_name = object_name
        self.journal = journal
        self.out = out or sys.stderr
        self.info: ServerInfo | None = None

    def check_server(self) -> ServerInfo:
        """The server's info (waiting for it if it is away); a protocol or object mismatch is an error."""
        if self.info is None:
            info = self.client.info()
            if info.protocol != PROTOCOL:
                raise LabellerMismatchError(f"robot labeller at {self.client.url} speaks {info.protocol!r}; "
                                            f"this learner speaks {PROTOCOL!r}")
            if info.object is not None and info.object != self.object_name:
                raise LabellerMismatchError(f"robot labeller at {self.client.url} pushes {info.object!r}; "
                                            f"this run learns {self.object_name!r}")
            b = info.push_bounds
            outside = int(((np.abs(self.pool_u[:, 1]) > b.offset_max) | (self.pool_u[:, 2] > b.distance_max)).sum())
            if outside:
                print(f"robot labeller at {self.client.url}: {outside} of the {len(self.pool_u)} pool pushes lie outside "
                      f"its bounds (offset ±{b.offset_max}, distance ≤ {b.distance_max} m); chosen ones are recorded as "
                      "failed, never pushed", file=self.out, flush=True)
            self.info = info
        return self.info

    def label(self, rows: np.ndarray) -> np.ndarray:
        idx = np.asarray(rows, dtype=np.int64)
        ids = [int(self.pool_push_id[i]) for i in idx]
        row_of = dict(zip(ids, idx))
        pending = [p for p in ids if p not in self.journal.final]
        if pending:
            self.check_server()
        while pending:
            chunk = pending[: self.config.pushes_per_request]
            orders = [self._order(p, int(row_of[p])) for p in chunk]
            reply = self.client.label(LabelRequest(run=self.run, pushes=orders))
            got = {(lab.push_id, lab.attempt): lab for lab in reply.labels}
            if len(reply.labels) != len(orders) or set(got) != {(o.push_id, o.attempt) for o in orders}:
                raise LabellerProtocolError(f"robot labeller answered {sorted(got)} for the pushes "
                                            f"{[(o.push_id, o.attempt) for o in orders]}")
            for o in orders:
                self._judge(o, got[(o.push_id, o.attempt)])
            pending = [p for p in pending if p not in self.journal.final]
        out = np.full((len(ids), 3), np.nan)
        for k, p in enumerate(ids):
            entry = self.journal.final[p]
            if entry.verdict == "accepted":
                out[k] = effect(np.asarray(entry.start), np.asarray(entry.end))
        self.delivered(self.journal.final[p].status for p in ids)
        return out

    def _order(self, push_id: int, row: int) -> PushOrder:
        s, o, d = self.pool_u[row]
        try:
            start = CommandedPose.of(self.pool_start[row])
        except ValidationError as e:  # a dataset's start the protocol cannot carry: the data's fault, named
            err = e.errors(include_url=False)[0]
            raise UserError(f"pool push {push_id}: its recorded start pose {self.pool_start[row].tolist()} cannot be sent "
                            f"to a robot ({'.'.join(map(str, err['loc']))}: {err['msg']})") from None
        return PushOrder(push_id=push_id, attempt=self.journal.tries.get(push_id, 0), side=int(s), offset=float(o),
                         distance=float(d), start=start)

    def _judge(self, order: PushOrder, label: PushLabel) -> None:
        """Accept, refuse (ask again) or fail one label, and journal the verdict."""
        problem = None
        if label.status == OK:
            problem = label_problem(order.u(), _arr(label.start), _arr(label.end), self.size_xy, self.friction,
                                    self.config.pusher_radius, self.config.tolerance)
        elif label.status in RETRY_STATUSES:
            problem = f"{label.status}: {label.reason}"
        verdict: Verdict = "failed"
        status, reason = label.status, label.reason
        if label.status == OK and problem is None:
            verdict = "accepted"
        elif problem is not None:
            last = order.attempt + 1 >= self.config.attempts
            verdict, status, reason = ("failed", REFUSED, problem) if last else ("refused", label.status, problem)
            print(f"robot labeller: push {order.push_id} refused (attempt {order.attempt + 1}/{self.config.attempts}): "
                  f"{problem}; {'recorded as failed' if last else 'asking again'}", file=self.out, flush=True)
        self.journal.append(JournalEntry(push_id=order.push_id, attempt=order.attempt, verdict=verdict, status=status,
                                         start=_list(label.start), end=_list(label.end), reason=reason,
                                         u=order.u().tolist(), replayed=label.replayed))
        if verdict == "failed" and status in INVALID_STATUSES and self.check_server().can_reset:
            self.client.reset(None)  # the object left the table or tipped: have it put back before the next push


def _arr(p: Pose | None) -> np.ndarray | None:
    return None if p is None else p.array()


def _list(p: Pose | None) -> list[float | None] | None:
    return None if p is None else [v if math.isfinite(v) else None for v in p.array().tolist()]


def open_labeller(config: RemoteLabelsConfig, run: str, data: Mapping[str, Any], size_xy: Any, friction: float,
                  object_name: str, journal_path: str | Path, out: IO[str] | None = None) -> RemoteLabeller:
    """A RemoteLabeller with its client (the token read now) and its journal."""
    client = RobotClient(config, token_for(config), out=out)
    return RemoteLabeller(client, run, data, size_xy, friction, object_name, LabelJournal(journal_path), out)


def for_cell(cell: RemoteCell, data: Mapping[str, Any]) -> RemoteLabeller:
    """The labeller of a sweep's learning cell with `labels: remote`; its journal under the
    settings' journal_dir, named for the run."""
    from components.objects import load_object

    run = run_name(cell.identity, f"{cell.object}/{cell.method}/seed{cell.seed}", data)
    journal = paths.in_repo(cell.settings.journal_dir) / (run.replace("/", "__") + ".jsonl")
    return open_labeller(cell.settings, run, data, data["size_xy"], load_object(cell.object).friction, cell.object,
                         journal)


def for_learn(config: RemoteLabelsConfig, ident: dict[str, Any], pool: Any, object_name: str, size_xy: Any,
              friction: float, out_dir: Path) -> RemoteLabeller:
    """The labeller of `activepusher learn --labels remote`: journal in the run's folder."""
    from components import dataset as ds

    data = {"pool_u": ds.arrays(pool)[0], "pool_start": pool[ds.START_COLUMNS].to_numpy(np.float64),
            "pool_push_id": pool["push_id"].to_numpy(np.int64)}
    method = Method(ident["model"], ident["strategy"])
    run = run_name(identity_text(ident), f"learn/{object_name}/{method}/seed{ident['seed']}", data)
    labeller = open_labeller(config, run, data, size_xy, friction, object_name, out_dir / "labels.jsonl")
    labeller.check_server()  # a wrong token, URL or server stops here, before --out is made
    return labeller
