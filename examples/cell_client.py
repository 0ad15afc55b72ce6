#!/usr/bin/env python3
"""A minimal robot-cell controller for `dsmc run --listen` (docs/protocol.md).

It plays a simulated cell whose hidden conditions you name: parts that are stuck do not
move when unscrewed or pulled, missing parts are absent (and the camera says so at the
inspection). Standard library only, so it runs wherever Python 3 does.

    dsmc solve examples/motor_one_lid.dsm --scenario II -o motor.policy.json
    dsmc run motor.policy.json --listen 127.0.0.1:7878 &
    python3 examples/cell_client.py 127.0.0.1:7878 --stuck screw1
"""

import argparse
import json
import socket
import sys


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("address", help="host:port of `dsmc run --listen`")
    ap.add_argument("--stuck", action="append", default=[], help="a part that will not move")
    ap.add_argument("--missing", action="append", default=[], help="a part that is not there")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()

    host, port = args.address.rsplit(":", 1)
    with socket.create_connection((host, int(port)), timeout=30) as sock:
        reader = sock.makefile("r", encoding="utf-8")
        writer = sock.makefile("w", encoding="utf-8")

        def send(msg):
            writer.write(json.dumps(msg) + "\n")
            writer.flush()

        # A controller should cope with errors: show one on purpose.
        send({"type": "hello from the cell"})
        for line in reader:
            msg = json.loads(line)
            kind = msg.get("type")
            if not args.quiet:
                print("<-", line.strip())
            if kind == "inspect":
                seen = msg["condition"] == "missing" and msg["part"] in args.missing
                send({"type": "reading", "step": msg["step"], "value": seen})
            elif kind == "action":
                part = msg.get("part")
                if part in args.missing:
                    result = "absent"
                elif msg["kind"] == "destroy":
                    result = "destroyed"
                elif part in args.stuck:
                    result = "not_moved"
                else:
                    result = "moved"
                send({"type": "observation", "step": msg["step"], "result": result})
            elif kind == "done":
                print(json.dumps({"success": msg["success"], "time_s": msg["time_s"],
                                  "steps": [s["what"] for s in msg["steps"]]}))
                return 0 if msg["success"] else 1
    print("the runtime closed the connection before the end", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
