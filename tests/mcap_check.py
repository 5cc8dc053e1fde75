"""Reads an aware MCAP recording with the official Python reader (the `mcap` package) and checks
that its summary agrees with its messages.

Usage: python3 tests/mcap_check.py FILE.mcap [--json]
Prints a JSON object: profile, channels (topic -> schema name, encoding, count). Exits 1 if the
summary is missing, a channel has no schema, the statistics disagree with the messages read, or
(with --json) a message does not parse as JSON or does not validate against its channel's JSON
Schema.
"""
import json
import sys

import jsonschema
from mcap.reader import make_reader

path = sys.argv[1]
want_json = "--json" in sys.argv[2:]
problems = []
with open(path, "rb") as f:
    reader = make_reader(f)
    header = reader.get_header()
    summary = reader.get_summary()
    if summary is None:
        print(json.dumps({"error": "no summary"}))
        sys.exit(1)
    validators = {}
    counts = {}
    total = 0
    for schema, channel, message in reader.iter_messages():
        if schema is None:
            problems.append(f"channel {channel.topic} has no schema")
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        total += 1
        if want_json:
            try:
                value = json.loads(message.data)
            except ValueError as e:
                problems.append(f"{channel.topic}: a message is not JSON: {e}")
                continue
            if schema.id not in validators:
                validators[schema.id] = jsonschema.Draft202012Validator(json.loads(schema.data))
            for err in validators[schema.id].iter_errors(value):
                if len(problems) < 20:
                    problems.append(f"{channel.topic}: {err.message}")
    stats = summary.statistics
    if stats is not None and stats.message_count != total:
        problems.append(f"statistics say {stats.message_count} messages, read {total}")
    for cid, n in (stats.channel_message_counts.items() if stats else []):
        topic = summary.channels[cid].topic
        if counts.get(topic, 0) != n:
            problems.append(f"{topic}: statistics {n}, read {counts.get(topic, 0)}")
    out = {
        "profile": header.profile,
        "messages": total,
        "chunks": len(summary.chunk_indexes),
        "channels": {
            ch.topic: {
                "schema": summary.schemas[ch.schema_id].name,
                "schema_encoding": summary.schemas[ch.schema_id].encoding,
                "message_encoding": ch.message_encoding,
                "count": counts.get(ch.topic, 0),
            }
            for ch in summary.channels.values()
        },
        "metadata": [m.name for m in reader.iter_metadata()],
        "attachments": [a.name for a in reader.iter_attachments()],
        "problems": problems,
    }
    print(json.dumps(out))
    sys.exit(1 if problems else 0)
