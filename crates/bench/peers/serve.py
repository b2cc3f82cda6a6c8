"""The request loop of the peers that `cargo xtask perf --peers` times in rounds paired with its own
(docs/PERFORMANCE.md): each work is warmed up, then {"ready": true} is printed, and each stdin line
"NAME SECONDS" is answered by running whole calls of that work for at least SECONDS and printing
{"name", "calls", "s_per_call"}; "quit" or the end of stdin ends it.
"""
import json
import sys
import time


def serve(works, warmup_s):
    """`works`: name -> a function doing one item of work per call."""
    for work in works.values():
        t = time.perf_counter()
        while time.perf_counter() - t < warmup_s:
            work()
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        parts = line.split()
        if not parts or parts[0] == "quit":
            break
        if len(parts) != 2 or parts[0] not in works:
            print(json.dumps({"error": f"expected 'NAME SECONDS' with a known name, got {line.strip()!r}"}),
                  flush=True)
            continue
        work, seconds = works[parts[0]], float(parts[1])
        calls = 0
        t = time.perf_counter()
        while True:
            work()
            calls += 1
            elapsed = time.perf_counter() - t
            if elapsed >= seconds:
                break
        print(json.dumps({"name": parts[0], "calls": calls, "s_per_call": elapsed / calls}), flush=True)
