#!/usr/bin/env python3
"""Parses a Prometheus text exposition (stdin) with the prometheus-client
package's own parser (an independent reader of what amb panel's /metrics
writes) and prints one JSON object: for every family its type, and every
sample as {"name": ..., "labels": {...}, "value": ...}.
Exit 1 with the parser's message if the text does not parse."""
import json
import sys

from prometheus_client.parser import text_string_to_metric_families


def main():
    text = sys.stdin.read()
    out = {}
    try:
        for fam in text_string_to_metric_families(text):
            out[fam.name] = {
                "type": fam.type,
                "samples": [
                    {"name": s.name, "labels": dict(s.labels), "value": s.value}
                    for s in fam.samples
                ],
            }
    except Exception as e:  # the parser's own error, verbatim
        print(f"prom_parse: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(1)
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
