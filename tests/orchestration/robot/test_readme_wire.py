"""The README's wire example ("Your robot", the labeller protocol) is a real exchange with
`robot serve --executor sim --object cracker_box`: this test makes the exchange, renders it and
fails if the README shows anything else. With ACTIVEPUSHER_WRITE_README=1 it writes the rendering
into the README instead (between its two markers, nothing else), after a change to the protocol."""

from __future__ import annotations

import json
import os
from typing import Any

import requests

from components.config import REPO_ROOT

START = "<!-- robot wire example: written from a real exchange by tests/orchestration/robot/test_readme_wire.py -->\n"
END = "<!-- end of the robot wire example -->"
WRITE = "ACTIVEPUSHER_WRITE_README"
REQUEST = {"run": "demo", "pushes": [
    {"push_id": 7, "side": 0, "offset": 0.1, "distance": 0.1, "start": {"x": 0.0, "y": 0.0, "theta": 0.0}},
    {"push_id": 8, "side": 1, "offset": 0.0, "distance": 0.35}]}


def rounded(value: Any) -> Any:
    """Floats to 6 digits (the simulator's last digits are the machine's, not the protocol's)."""
    if isinstance(value, float):
        return round(value, 6)
    if isinstance(value, dict):
        return {k: rounded(v) for k, v in value.items()}
    if isinstance(value, list):
        return [rounded(v) for v in value]
    return value


def compact(value: Any) -> str:
    return json.dumps(rounded(value), separators=(",", ":"), ensure_ascii=False)


def listed(head: str, opening: str, items: list[Any]) -> str:
    """`head` and the object's `opening`, then one item a line, as a reader scans them."""
    rows = ",\n".join(f"    {compact(i)}" for i in items)
    return f"{head}{opening}[\n{rows}]}}"


def test_the_readme_wire_example_is_a_real_exchange(robot) -> None:
    server = robot("--executor", "sim", "--object", "cracker_box")
    info = requests.get(server.url + "/v1/info", headers=server.auth(), timeout=30)
    label = requests.post(server.url + "/v1/label", json=REQUEST, headers=server.auth(), timeout=60)
    again = requests.post(server.url + "/v1/label", json={**REQUEST, "pushes": REQUEST["pushes"][:1]},
                          headers=server.auth(), timeout=60)
    bare = requests.post(server.url + "/v1/label", json=REQUEST, timeout=30)
    assert (info.status_code, label.status_code, again.status_code, bare.status_code) == (200, 200, 200, 401)
    assert [lab["status"] for lab in label.json()["labels"]] == ["ok", "out_of_bounds"]
    assert again.json()["labels"][0]["replayed"] is True

    block = "\n".join([
        "```",
        "GET /v1/info",
        f"→ 200 {compact(info.json())}",
        "",
        listed("POST /v1/label  ", f'{{"run":{json.dumps(REQUEST["run"])},"pushes":', REQUEST["pushes"]),
        listed("→ 200 ", '{"labels":', label.json()["labels"]),
        "",
        f"POST /v1/label  {compact({**REQUEST, 'pushes': REQUEST['pushes'][:1]})}   (the same push asked again)",
        f"→ 200 {compact(again.json())}",
        "",
        "POST /v1/label  (no Authorization header)",
        f"→ 401 {compact(bare.json())}",
        "```",
        "",
    ])
    readme = REPO_ROOT / "README.md"
    text = readme.read_text()
    a, b = text.index(START) + len(START), text.index(END)
    if os.environ.get(WRITE) == "1":
        readme.write_text(text[:a] + block + text[b:])
    assert text[a:b] == block or os.environ.get(WRITE) == "1", (
        f"README's wire example is not what the server answers now; rerun this test with {WRITE}=1 to write it")
