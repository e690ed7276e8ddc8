"""A reference client of vsgm-bench's agent protocol (docs/SERVING.md), written without vsgm_bench:
HTTP, MessagePack and numpy arrays as {"__ndarray__", "data", "dtype", "shape"} maps are all a
client in any language needs. It plays one synthetic step with a served agent and prints what came
back: `vsgm-bench serve-agent --agent random --port 8765`, then
`python scripts/agent_client.py http://127.0.0.1:8765` ($VSGM_AGENT_TOKEN: the token, if the server has one).
"""

import os
import sys

import httpx
import msgpack
import numpy as np


def encode(value):
    if isinstance(value, np.ndarray):
        return {"__ndarray__": True, "data": value.tobytes(), "dtype": value.dtype.str, "shape": list(value.shape)}
    raise TypeError(type(value))


def decode(value):
    if value.get("__ndarray__"):
        return np.frombuffer(value["data"], dtype=value["dtype"]).reshape(value["shape"])
    return value


def call(http, method, path, body=None):
    reply = http.request(method, path, content=None if body is None else msgpack.packb(body, default=encode))
    answer = msgpack.unpackb(reply.content, object_hook=decode)
    if reply.is_error:
        raise SystemExit(f"{method} {path}: HTTP {reply.status_code} {answer['error']}: {answer['message']}")
    return answer


def main(url, token=None):
    headers = {"VSGM-Protocol": "1", "Content-Type": "application/msgpack"}
    if token:
        headers["Authorization"] = f"Bearer {token}"
    with httpx.Client(base_url=url, headers=headers, timeout=120) as http:
        info = call(http, "GET", "/info")
        print(f"{info['agent']} reads {', '.join(info['requirements']['channels'])}")
        goal, instructions = "Put a washed apple in the fridge.", ["Walk to the apple.", "Pick it up."]
        task = {"goal": goal, "instructions": instructions, "camera_intrinsics": None}
        session = call(http, "POST", "/sessions", {"task": task})["session"]
        obs = {"rgb": np.zeros((300, 300, 3), np.uint8), "goal": goal, "instructions": instructions}
        action = call(http, "POST", f"/sessions/{session}/act", {"obs": obs})["action"]
        mask = action["mask"]
        print(f"action {action['action']}, mask {'none' if mask is None else f'{int(mask.sum())} pixels'}")
        print(f"summary {call(http, 'DELETE', f'/sessions/{session}')['summary']}")
        return action


if __name__ == "__main__":
    main(sys.argv[1], os.environ.get("VSGM_AGENT_TOKEN"))
