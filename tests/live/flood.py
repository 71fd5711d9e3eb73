"""A flood of the live page's WebSocket, as a script on the same computer would send it:
``python -m tests.live.flood URL --sockets K --messages N [--bytes B] [--origin O]``. Opens
``K`` sockets (each from ``from=0``), sends ``N`` note messages on each as fast as it can (or one
message of ``B`` bytes), and prints one JSON line: per socket, whether it opened, the messages
it sent before the server closed it, the close code and reason, and the seconds it took."""

from __future__ import annotations

import argparse
import json
import time

from simple_websocket import Client, ConnectionClosed, ConnectionError
from wsproto.utilities import LocalProtocolError


def flood_one(url: str, origin: str, messages: int, size: int | None) -> dict:
    """One socket's flood; what happened to it."""
    started = time.perf_counter()
    try:
        ws = Client.connect(url, headers={"Origin": origin})
    except ConnectionError as refused:
        return {"opened": False, "status": refused.status_code, "sent": 0}
    sent = 0
    try:
        if size is not None:
            ws.send(json.dumps({"type": "note", "kind": "on", "pitch": 60, "pad": "x" * size}))
            sent = 1
        else:
            for k in range(messages):
                pitch = 48 + k % 24
                ws.send(json.dumps({"type": "note", "kind": "on", "pitch": pitch, "id": k}))
                ws.send(json.dumps({"type": "note", "kind": "off", "pitch": pitch, "id": k}))
                sent += 2
        deadline = time.monotonic() + 5
        while ws.connected and time.monotonic() < deadline:
            ws.receive(timeout=0.2)
    # closed by the server while sending: seen as closed, as a socket error, or (its close frame
    # read between two sends) as a send refused in the closing state
    except (ConnectionClosed, OSError, LocalProtocolError):
        pass
    finally:
        if ws.connected:
            ws.close()
    return {
        "opened": True,
        "sent": sent,
        "code": ws.close_reason,
        "reason": ws.close_message,
        "seconds": time.perf_counter() - started,
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("url", help="the page's WebSocket, e.g. ws://127.0.0.1:5050/ws?from=0")
    parser.add_argument("--origin", help="the Origin header (default: the page's own)")
    parser.add_argument("--sockets", type=int, default=1)
    parser.add_argument("--messages", type=int, default=2000, help="note pairs on each socket")
    parser.add_argument("--bytes", type=int, help="send one message this long instead")
    args = parser.parse_args()
    origin = args.origin or "http://" + args.url.split("://", 1)[1].split("/", 1)[0]
    results = [flood_one(args.url, origin, args.messages, args.bytes) for _ in range(args.sockets)]
    print(json.dumps(results))


if __name__ == "__main__":
    main()
