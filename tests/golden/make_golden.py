"""Regenerate the golden key-frames (``make golden``): run only when a change is *meant* to move keys.

Every method on every file of the shared corpus, with default options, at its
own count (the methods that choose one) and at 2% and 5% of the frames, and
near-optimal and optimal with ``objective="worst"`` at 2% and 5%. The
committed ``keyframes.json`` is what ``tests/test_golden.py`` checks against.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from golden_runs import GOLDEN_PATH, golden_keys  # noqa: E402


def main() -> int:
    keys = golden_keys()
    GOLDEN_PATH.write_text(json.dumps(keys, indent=0, sort_keys=True) + "\n", encoding="utf-8")
    print(f"wrote {GOLDEN_PATH}: {sum(len(v) for v in keys.values())} runs on {len(keys)} files")
    return 0


if __name__ == "__main__":
    sys.exit(main())
