"""Check a manifest.json against docs/manifest.schema.json (JSON Schema 2020-12).

    python scripts/check_manifest.py DIR/manifest.json [...]     # jsonschema (.venv has it)
"""

import argparse
import json
from pathlib import Path

from jsonschema import Draft202012Validator

SCHEMA = Path(__file__).resolve().parent.parent / "docs" / "manifest.schema.json"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("manifests", nargs="+", type=Path)
    args = parser.parse_args()
    schema = json.loads(SCHEMA.read_text())
    Draft202012Validator.check_schema(schema)
    validator = Draft202012Validator(schema)
    failed = False
    for path in args.manifests:
        errors = sorted(validator.iter_errors(json.loads(path.read_text())), key=lambda e: list(e.path))
        for e in errors:
            print(f"{path}: {'/'.join(map(str, e.path)) or '(top)'}: {e.message}")
        failed |= bool(errors)
        if not errors:
            print(f"{path}: matches {SCHEMA.name}")
    if failed:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
