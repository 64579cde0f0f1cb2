#!/usr/bin/env python3
"""The package folder and executable of each named integration test, from the JSON messages of
`cargo test --no-run --message-format=json` on stdin, one `DIR EXE` line each; exits 1 unless
every name was found once."""
import json
import os
import sys

wanted = set(sys.argv[1:])
found = {}
for line in sys.stdin:
    try:
        msg = json.loads(line)
    except json.JSONDecodeError:
        continue
    target = msg.get("target", {})
    if (
        msg.get("reason") == "compiler-artifact"
        and msg.get("executable")
        and "test" in target.get("kind", [])
        and target.get("name") in wanted
    ):
        found.setdefault(target["name"], []).append(
            (os.path.dirname(msg["manifest_path"]), msg["executable"])
        )
missing = sorted(wanted - found.keys())
twice = sorted(n for n, v in found.items() if len(v) > 1)
if missing or twice:
    sys.exit(f"test executables: missing {missing}, more than one {twice}")
for name in sys.argv[1:]:
    print(*found[name][0])
