"""Validates every line of a JSON Lines session log against interfaces/schema/session-log.schema.json.

Usage: python3 tests/schema_check.py LOG.jsonl
Prints the number of lines checked; exits 1 with the first problems if any line does not validate.
"""
import json
import pathlib
import sys

import jsonschema

schema_path = pathlib.Path(__file__).resolve().parent.parent / "interfaces" / "schema" / "session-log.schema.json"
schema = json.loads(schema_path.read_text())
jsonschema.Draft202012Validator.check_schema(schema)
validator = jsonschema.Draft202012Validator(schema)

bad = 0
n = 0
with open(sys.argv[1]) as f:
    for n, line in enumerate(f, 1):
        for err in validator.iter_errors(json.loads(line)):
            bad += 1
            if bad <= 5:
                print(f"line {n}: {err.message}", file=sys.stderr)
print(f"{n} lines checked, {bad} problems")
sys.exit(1 if bad else 0)
