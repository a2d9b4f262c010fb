"""How a learner reaches a robot server and judges its replies (`learning.remote.*` of a sweep,
`learn --robot/--token-file/--give-up-after`): the settings, and the check of its token file
that runs before any work. Its own module, so that a sweep's schema and the learner's HTTP client
(`orchestration.execution.remote_labeller`) both import the settings without the sweep importing
the client.
"""

from __future__ import annotations

from typing import Annotated
from urllib.parse import urlsplit

from pydantic import Field, field_validator

from components import paths
from components.config import ConfigError, StrictModel
from components.learning.labeller_protocol import read_token
from components.simulation.config import SimConfig

Positive = Annotated[float, Field(gt=0)]
PosInt = Annotated[int, Field(gt=0)]


class RemoteLabelsConfig(StrictModel):
    """How a learner reaches a robot server and judges its replies (`learning.remote.*`)."""

    url: str = "http://127.0.0.1:8765"
    # relative to the repository unless absolute ('' would name the repository itself)
    token_file: Annotated[str, Field(min_length=1)] = str(paths.ROBOT_TOKEN.relative_to(paths.REPO_ROOT))
    pushes_per_request: PosInt = 10  # a request's batch; its labels are journalled as its reply arrives
    attempts: PosInt = 3  # asks per push before a refused reply makes it a failed label
    request_timeout: Positive = 600.0  # s: a batch on a robot takes its pushes' time
    backoff_initial: Positive = 0.5  # s before the first retry of an unreachable server, doubling …
    backoff_max: Positive = 30.0  # … up to this
    give_up_after: Annotated[float, Field(gt=0, le=7 * 24 * 3600)] = 900.0  # s unreachable before the run stops
    tolerance: Annotated[float, Field(ge=0)] = 0.01  # m: measurement noise allowed beyond the displacement bound
    pusher_radius: Positive = SimConfig.model_fields["pusher_radius"].default  # m: the rod's, for that bound
    journal_dir: str = str((paths.ROBOT_DIR / "journal").relative_to(paths.REPO_ROOT))  # sweeps' label journals

    @field_validator("url")
    @classmethod
    def _url(cls, v: str) -> str:
        """Checked where it is declared, so a sweep's --dry-run refuses what the learner could not use."""
        example = "an http:// or https:// address such as http://127.0.0.1:8765"
        if any(c.isspace() for c in v) or not v.isprintable():
            raise ValueError(f"must be {example}, with no spaces; got {v!r}")
        try:
            parts = urlsplit(v)
            port = parts.port  # ValueError for a port out of 0..65535 or not a number
        except ValueError as e:
            raise ValueError(f"must be {example}; {v!r}: {e}") from None
        if parts.scheme not in ("http", "https") or not parts.hostname:
            raise ValueError(f"must be {example}, got {v!r}")
        if port == 0 or parts.query or parts.fragment or parts.username is not None:
            raise ValueError(f"must be {example} (a port in 1..65535, no user, query or fragment), got {v!r}")
        return v.rstrip("/")



def token_for(config: RemoteLabelsConfig) -> str:
    """The token the config names (ConfigError, one line, if it cannot be read): checked before any work."""
    return read_token(paths.in_repo(config.token_file))



def check_config(config: RemoteLabelsConfig) -> None:
    """Before any work: the token file reads (the server may still be away: that is waited for)."""
    try:
        token_for(config)
    except ConfigError as e:
        raise ConfigError(f"learning.remote.token_file: {e}") from None
