"""Key-frames pinned: every method on the shared corpus gives exactly the committed keys.

A change that moves any key fails here until ``make golden`` regenerates
``tests/golden/keyframes.json`` deliberately (and the commit says why).
"""

from __future__ import annotations

import json

import pytest

from golden_runs import GOLDEN_PATH, golden_keys

pytestmark = pytest.mark.corpus


def test_every_method_gives_the_committed_keyframes_on_the_whole_corpus(real_files) -> None:
    expected = json.loads(GOLDEN_PATH.read_text(encoding="utf-8"))
    got = golden_keys()
    assert sorted(got) == sorted(expected), "the corpus changed: regenerate with make golden"
    moved = [f"{f} {run}" for f in expected for run in expected[f] if got[f].get(run) != expected[f][run]]
    assert not moved, f"{len(moved)} runs moved keys (make golden if meant), e.g. {moved[:5]}"
