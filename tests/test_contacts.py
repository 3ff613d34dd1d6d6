"""Foot contacts: checked against the force plates and the lab's gait events of a real C3D file."""

from __future__ import annotations

import ezc3d
import numpy as np
import pytest

import keyposer
from keyposer.contacts import ContactRule, Contacts, detect_contacts, foot_slide

GAIT = "c3d_gait__keenon_nimblephysics/JA1Gait35.c3d"  # 8 force plates, 1500 Hz analog, 250 Hz markers
TOLERANCE_AT_120HZ = 2  # the target: onsets and offsets within 2 frames at 120 Hz


def _plate_contacts(path) -> list[tuple[float, float]]:
    """Each loaded plate's (first, last) marker frame with more than 20 N vertical force."""
    c = ezc3d.c3d(str(path))
    p = c["parameters"]
    analogs = c["data"]["analogs"][0]
    per_frame = p["ANALOG"]["RATE"]["value"][0] / p["POINT"]["RATE"]["value"][0]
    out = []
    for channel in p["FORCE_PLATFORM"]["CHANNEL"]["value"][2]:  # Fz of each plate
        loaded = np.flatnonzero(np.abs(analogs[channel - 1]) > 20.0)
        if len(loaded):
            out.append((loaded[0] / per_frame, loaded[-1] / per_frame))
    return out


def _gait_events(path, first_frame: int) -> list[tuple[str, str, float]]:
    """The file's own (side, label, frame) gait events: 'Foot Strike' and 'Foot Off'."""
    ev = ezc3d.c3d(str(path))["parameters"]["EVENT"]
    rate = 250.0
    times = ev["TIMES"]["value"][1]
    return [
        (side[0], label, t * rate - first_frame)
        for side, label, t in zip(ev["CONTEXTS"]["value"], ev["LABELS"]["value"], times, strict=True)
    ]


def _foot_intervals(contacts: Contacts, side: str) -> list[tuple[int, int]]:
    """A foot is on the ground when any of its points is (markers named L... or R...)."""
    mask = contacts.mask()[:, [n.upper().startswith(side) for n in contacts.point_names]].any(axis=1)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


@pytest.fixture(scope="module")
def gait(data):
    return data / GAIT, keyposer.load(data / GAIT)


def test_contacts_match_the_force_plates(gait):
    path, motion = gait
    tolerance = TOLERANCE_AT_120HZ * motion.fps / 120.0
    contacts = detect_contacts(motion)
    feet = _foot_intervals(contacts, "L") + _foot_intervals(contacts, "R")
    plates = _plate_contacts(path)
    assert len(plates) == 4
    for on, off in plates:  # every plate contact is found, its ends within tolerance
        nearest = min(feet, key=lambda iv: abs(iv[0] - on))
        assert abs(nearest[0] - on) <= tolerance, (nearest, on)
        assert abs(nearest[1] - off) <= tolerance, (nearest, off)


def test_contacts_match_the_labs_gait_events(gait):
    path, motion = gait
    tolerance = TOLERANCE_AT_120HZ * motion.fps / 120.0
    contacts = detect_contacts(motion)
    events = _gait_events(path, motion.first_frame)
    assert len(events) == 10
    hits = 0
    for side, label, frame in events:
        ends = [iv[0] if label == "Foot Strike" else iv[1] for iv in _foot_intervals(contacts, side)]
        hits += min(abs(e - frame) for e in ends) <= tolerance
    assert hits >= 9  # the target: >= 90% of events


def test_hands_are_one_pattern_away(gait):
    _, motion = gait
    rule = ContactRule(points=("*wr*",))  # wrist markers: never on the ground in a run
    contacts = detect_contacts(motion, rule)
    assert contacts.point_names == ("LWR", "RWR") and contacts.count == 0


def test_a_perfect_reconstruction_slides_as_the_original(gait):
    _, motion = gait
    contacts = detect_contacts(motion)
    pts = motion.points()
    same = foot_slide(contacts, pts, pts)
    assert same is not None and same.travel_max == same.original_travel_max
    drift = pts.copy()  # every point glides sideways at 2 mm per frame (500 mm/s at 250 Hz)
    drift[:] = pts[0]
    drift[:, :, 0] += np.arange(motion.n_frames)[:, None] * 2.0
    slid = foot_slide(contacts, pts, drift)
    assert slid is not None
    assert slid.speed_mean == pytest.approx(500.0) and slid.speed_p95 == pytest.approx(500.0)
    longest = max(b - a for ivs in contacts.intervals for a, b in ivs)
    assert slid.travel_max == pytest.approx(2.0 * longest)


def test_rule_rejects_nonsense():
    with pytest.raises(ValueError):
        ContactRule(height_on=0.05, height_off=0.01)
    with pytest.raises(ValueError):
        ContactRule(points=())
