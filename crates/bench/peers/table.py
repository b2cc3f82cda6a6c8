"""Turns target/perf/latest.jsonl (from `cargo xtask perf [--peers]`) into the Markdown table of
docs/PERFORMANCE.md.  usage: table.py [target/perf/latest.jsonl]"""
import json
import sys

path = sys.argv[1] if len(sys.argv) > 1 else "target/perf/latest.jsonl"
rows = [json.loads(l) for l in open(path) if l.strip()]


def g(x, nd=4):
    if x is None:
        return ""
    if isinstance(x, float):
        return f"{x:.{nd}g}"
    return str(x)


print("| figure | unit | ours | peer | peer value | ratio (× faster) | goal | met | threads | cycles/item | limit | of limit |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    if r["name"] == "peer/versions":
        continue
    met = {True: "yes", False: "**no**", None: ""}[r.get("goal_met")]
    print(f"| `{r['name']}` | {r['unit']} | {g(r['value'])} | {r.get('peer', '')} | {g(r.get('peer_value'))} | "
          f"{g(r.get('ratio'), 3)} | {r.get('goal', '')} | {met} | {r['threads']} | {g(r.get('cycles_per_item'), 3)} | "
          f"{g(r.get('limit'))} | {g(r.get('of_limit'), 2)} |")
for r in rows:
    if r["name"] == "peer/versions":
        print("\npeers: " + ", ".join(f"{k} {v}" for k, v in r["versions"].items()))
