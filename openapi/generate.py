"""Write (or check) ``openapi/<service>.json`` from each service's app.

    python openapi/generate.py          # write the specs
    python openapi/generate.py --check  # exit 1 and name the services whose spec drifted
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

#: service name -> module with ``create_app(settings=None)``
SERVICES = {
    "instance_manager": "instance_manager.main",
    "geometry_service": "geometry_service.main",
    "fieldbus_gateway": "fieldbus_gateway.main",
}


def spec_of(module: str) -> dict[str, Any]:
    app = importlib.import_module(module).create_app()
    spec: dict[str, Any] = app.openapi()
    return spec


def render(spec: dict[str, Any]) -> str:
    return json.dumps(spec, indent=2, sort_keys=True) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    args = parser.parse_args(argv)
    drifted = []
    for name, module in SERVICES.items():
        path = HERE / f"{name}.json"
        text = render(spec_of(module))
        if args.check:
            if not path.exists() or path.read_text() != text:
                drifted.append(name)
        else:
            path.write_text(text)
            print(f"wrote {path.relative_to(HERE.parent)}")
    if drifted:
        print(f"openapi spec out of date for: {', '.join(drifted)} (run `make openapi`)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
