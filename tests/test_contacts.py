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
    spans = []  # each contact's planted frames, first to last: the travel is measured over those
    for c, ivs in enumerate(contacts.intervals):
        for a, b in ivs:
            frames = np.flatnonzero(contacts.planted[a : b + 1, c])
            spans += [frames[-1] - frames[0]] if len(frames) else []
    assert slid.travel_max == pytest.approx(2.0 * max(spans))


def test_rule_rejects_nonsense():
    with pytest.raises(ValueError):
        ContactRule(height_on=0.05, height_off=0.01)
    with pytest.raises(ValueError):
        ContactRule(points=())


WALK = "cmu_asfamc__Visdoom_mocapPlayer/07_01-walk.amc"


@pytest.fixture(scope="module")
def walk(data):
    return keyposer.load(data / WALK)


def test_contacts_keep_keeps_planted_feet_as_still_as_the_original(walk):
    ev = keyposer.Evaluator(walk)
    free = keyposer.extract(walk, "near-optimal")
    kept = keyposer.extract(walk, "near-optimal", contacts="keep")
    assert any("the slide in the objective" in n for n in kept.notes)
    before, after = ev.evaluate(free.keyframes).slide, ev.evaluate(kept.keyframes).slide
    assert before is not None and after is not None
    assert before.speed_p95 > 1.5 * before.original_speed_p95  # the problem is real here
    assert after.speed_p95 <= 1.5 * after.original_speed_p95
    # the slide is paid for by where the keys go, not by many more of them (module docs: the
    # fewest keys from the own count up with the mean error within 5% of the unconstrained)
    assert free.count <= kept.count <= 1.1 * free.count
    assert ev.mean_error(kept.keyframes) <= 1.05 * ev.mean_error(free.keyframes)
    assert kept.request.to_dict()["contacts"] == "keep"


@pytest.mark.parametrize("method", ["near-optimal", "optimal"])
def test_contacts_keep_at_an_asked_count_keeps_the_count(walk, method):
    # optimal's exact programme has no room for the slide: near-optimal's windows move its keys
    ev = keyposer.Evaluator(walk)
    kept = keyposer.extract(walk, method, count=21, contacts="keep")
    assert kept.count == 21
    after = ev.evaluate(kept.keyframes).slide
    assert after is not None and after.speed_p95 <= 1.5 * after.original_speed_p95


def test_contacts_keep_holds_under_an_error_budget(walk):
    ev = keyposer.Evaluator(walk)
    r = keyposer.extract(walk, "near-optimal", max_error="joint:30mm", contacts="keep")
    assert ev.bounded(r.keyframes, ("joint",))[0] <= r.budget_search.limits[0]
    after = ev.evaluate(r.keyframes).slide
    assert after is not None and after.speed_p95 <= 1.5 * after.original_speed_p95
    assert any(n.startswith("--contacts keep") for n in r.notes)


def test_contacts_keep_under_hermite_keeps_the_curves_feet_planted(walk):
    ev = keyposer.Evaluator(walk)
    free = keyposer.extract(walk, "near-optimal", interpolation="hermite")
    kept = keyposer.extract(walk, "near-optimal", interpolation="hermite", contacts="keep")
    before, after = ev.evaluate(free.keyframes, "hermite").slide, ev.evaluate(kept.keyframes, "hermite").slide
    assert before is not None and after is not None
    assert before.speed_p95 > 1.5 * before.original_speed_p95
    assert after.speed_p95 <= 1.5 * after.original_speed_p95
    assert kept.tangents is not None and len(kept.tangents) == kept.count


def test_keys_added_for_the_feet_that_they_do_not_need_are_removed(walk, monkeypatch):
    """``_prune``: under hermite fewer keys than the rounds of added keys left, the feet still
    planted by both definitions, the mean error within 5% of the method's own keys'."""
    from keyposer.constraints import contacts

    ev = keyposer.Evaluator(walk)
    own = keyposer.extract(walk, "near-optimal", interpolation="hermite")
    kept = keyposer.extract(walk, "near-optimal", interpolation="hermite", contacts="keep")
    monkeypatch.setattr(contacts, "PRUNE_PASSES", 0)
    monkeypatch.setattr(contacts, "MOVE_PASSES", 0)
    unpruned = keyposer.extract(walk, "near-optimal", interpolation="hermite", contacts="keep")
    assert own.count < kept.count < unpruned.count
    assert any("the feet did not need removed" in n for n in kept.notes)
    slide = ev.evaluate(kept.keyframes, "hermite").slide
    assert slide is not None and slide.speed_p95 <= 1.5 * slide.original_speed_p95
    assert slide.plain_speed_p95 is not None and slide.plain_original_speed_p95 is not None
    assert slide.plain_speed_p95 <= 1.5 * slide.plain_original_speed_p95
    assert ev.mean_error(kept.keyframes, "hermite") <= 1.05 * ev.mean_error(own.keyframes, "hermite")


def test_under_hermite_a_key_goes_where_a_neighbour_moved_holds_the_feet_without_it(walk, monkeypatch):
    """``_StretchJudge._removal_with_move``: after the removals alone, a key removed with one of its
    neighbours moved leaves fewer keys, the feet planted by both definitions and the mean error
    within 5% of the method's own keys' as the whole take plays them."""
    from keyposer.constraints import contacts

    ev = keyposer.Evaluator(walk)
    own = keyposer.extract(walk, "near-optimal", interpolation="hermite")
    moved = keyposer.extract(walk, "near-optimal", interpolation="hermite", contacts="keep")
    monkeypatch.setattr(contacts, "MOVE_PASSES", 0)
    unmoved = keyposer.extract(walk, "near-optimal", interpolation="hermite", contacts="keep")
    assert moved.count < unmoved.count
    assert not set(moved.keyframes) <= set(unmoved.keyframes)  # some key moved, not only removed
    assert contacts.ContactGoal(walk, ev).met(moved.keyframes, "hermite")
    assert ev.mean_error(moved.keyframes, "hermite") <= 1.05 * ev.mean_error(own.keyframes, "hermite")


def test_under_hermite_a_key_goes_where_both_its_neighbours_moved_hold_the_feet_without_it(monkeypatch):
    """``_StretchJudge._removal_with_two_moves``: on this gait trial, after the removals with one
    neighbour moved, no key can go with one moved (the best place of one: the mean error 1.004x
    its limit), one can with both moved: fewer keys, the goal met by both definitions and the mean
    error within 5% of the own keys', as the whole take plays them."""
    from corpus import motion_files
    from keyposer.constraints import contacts

    gait = next(f for f in motion_files() if f.relative.endswith("JA1Gait35.c3d"))
    motion = keyposer.load(gait.path, asf=gait.asf)
    ev = keyposer.Evaluator(motion)
    own = keyposer.extract(motion, "near-optimal", interpolation="hermite")
    both = keyposer.extract(motion, "near-optimal", interpolation="hermite", contacts="keep")
    monkeypatch.setattr(contacts, "TWO_MOVES", False)
    one = keyposer.extract(motion, "near-optimal", interpolation="hermite", contacts="keep")
    assert both.count < one.count
    assert contacts.ContactGoal(motion, ev).met(both.keyframes, "hermite")
    assert ev.mean_error(both.keyframes, "hermite") <= 1.05 * ev.mean_error(own.keyframes, "hermite")


def test_under_hermite_the_start_that_ends_with_fewest_keys_is_kept_within_the_error_allowance(monkeypatch):
    """Of the three starts keys are added to under hermite (the method's keys; those keys moved by
    the slerp segments' slide, and by the curves' stand-in), the one with fewest keys added, or
    fewest left by removals alone, is not always the one with fewest left after the moves: each
    start's removals and moves run, the fewest kept, and those meet the goal within 5% of the own
    keys' error."""
    from corpus import motion_files
    from keyposer.constraints import contacts

    walk = next(f for f in motion_files() if f.relative.endswith("male.walk-speed 4.AMC"))
    motion = keyposer.load(walk.path, asf=walk.asf)
    ev = keyposer.Evaluator(motion)
    own = keyposer.extract(motion, "near-optimal", interpolation="hermite")
    left = []
    with_moves = contacts._with_moves
    monkeypatch.setattr(contacts, "_with_moves", lambda *a, **k: left.append(with_moves(*a, **k)) or left[-1])
    kept = keyposer.extract(motion, "near-optimal", interpolation="hermite", contacts="keep")
    assert len(left) == 3 and kept.count == min(len(k) for k in left)
    assert contacts.ContactGoal(motion, ev).met(kept.keyframes, "hermite")
    assert ev.mean_error(kept.keyframes, "hermite") <= 1.05 * ev.mean_error(own.keyframes, "hermite")


def test_on_long_takes_removals_are_judged_on_their_stretch_and_taken_where_the_whole_take_holds(
    walk, monkeypatch
):
    """``_StretchJudge`` (takes of LOCAL_FRAMES or more; here every take): under hermite each
    removal played on a few keys either side, not the whole take. The keys meet the goal by both
    definitions within 5% of the own keys' error, as the whole take plays them, with about as many
    keys as judging every removal on the whole take; and a removal the stretch takes is checked
    whole (stretches too short to judge anything: the answer still meets the goal)."""
    from keyposer.constraints import contacts

    ev = keyposer.Evaluator(walk)
    own = keyposer.extract(walk, "near-optimal", interpolation="hermite")
    monkeypatch.setattr(contacts, "MOVE_PASSES", 0)  # (the moves run on short takes alone)
    whole = keyposer.extract(walk, "near-optimal", interpolation="hermite", contacts="keep")
    monkeypatch.setattr(contacts, "LOCAL_FRAMES", 0)
    played = []
    original = contacts._StretchJudge._stretch
    monkeypatch.setattr(
        contacts._StretchJudge, "_stretch", lambda self, k, t, i: played.append(i) or original(self, k, t, i)
    )
    local = keyposer.extract(walk, "near-optimal", interpolation="hermite", contacts="keep")
    assert played and abs(local.count - whole.count) <= 0.1 * whole.count
    goal = contacts.ContactGoal(walk, ev)
    assert goal.met(local.keyframes, "hermite")
    assert ev.mean_error(local.keyframes, "hermite") <= 1.05 * ev.mean_error(own.keyframes, "hermite")
    monkeypatch.setattr(contacts, "LOCAL_KEYS", 1)
    monkeypatch.setattr(contacts, "SPLICE_KEYS", 0)
    careless = keyposer.extract(walk, "near-optimal", interpolation="hermite", contacts="keep")
    assert goal.met(careless.keyframes, "hermite")
    assert ev.mean_error(careless.keyframes, "hermite") <= 1.05 * ev.mean_error(own.keyframes, "hermite")


@pytest.mark.parametrize("interpolation", ["slerp", "hermite"])
def test_pinned_keys_stay_when_keys_the_feet_do_not_need_are_removed(walk, interpolation):
    free = keyposer.extract(walk, "near-optimal", interpolation=interpolation, contacts="keep")
    pins = [int(f) for f in np.linspace(5, walk.n_frames - 6, 7).astype(int)]  # frames between keys
    pinned = keyposer.extract(walk, "near-optimal", interpolation=interpolation, keep=pins, contacts="keep")
    assert set(pins) <= set(pinned.keyframes) and not set(pins) <= set(free.keyframes)
    slide = keyposer.Evaluator(walk).evaluate(pinned.keyframes, interpolation).slide
    assert slide is not None and slide.speed_p95 <= 1.5 * slide.original_speed_p95


def test_contacts_keep_adds_keys_to_methods_that_keep_their_own_rule(walk):
    ev = keyposer.Evaluator(walk)
    free = keyposer.extract(walk, "uniform", count=21)
    kept = keyposer.extract(walk, "uniform", count=21, contacts="keep")
    assert set(free.keyframes) < set(kept.keyframes)  # uniform's keys, and more
    assert any("added" in n and "where planted feet slid" in n for n in kept.notes)
    after = ev.evaluate(kept.keyframes).slide
    assert after is not None and after.speed_p95 <= 1.5 * after.original_speed_p95


@pytest.mark.parametrize("interpolation", ["slerp", "hermite"])
def test_slide_costs_count_the_planted_samples_over_the_limit(walk, interpolation):
    """Each segment played from its two keys alone (under hermite, a curve whose tangents are fitted
    to the segment's own frames) and its planted samples over the limit counted."""
    from keyposer.contacts import horizontal_speed
    from keyposer.objectives.slide import HermiteSlideCosts, SlideCosts

    ev = keyposer.Evaluator(walk)
    contacts = ev.contacts
    limit = 2.0 * np.percentile(contacts.speeds(ev.points)[contacts.planted], 95)
    costs = (SlideCosts if interpolation == "slerp" else HermiteSlideCosts)(walk, contacts, limit)
    rng = np.random.default_rng(3)
    a = np.append(rng.integers(0, walk.n_frames - 40, 25), 10)
    b = a + np.append(rng.integers(2, 40, 25), 1)  # and one segment of no frame between
    played, pair, frame, _ = costs._play(a, b)
    got = costs.cost(a, b)
    for i, (x, y, value) in enumerate(zip(a, b, got, strict=True)):
        # independently: the whole-motion reconstruction from the keys x and y (hermite's tangents
        # fitted over the frames between them: the segment's own), its contact points on frames
        # x..y (np.gradient: central inside, one-sided at the two keys)
        points = keyposer.reconstruct(walk, [x, y], interpolation).points()
        points = points[x : y + 1, list(contacts.point_index)]
        assert np.array_equal(frame[pair == i], np.arange(x, y + 1))
        # (one frame between: two tangents fit it, each fit's ridge picks its own, 3e-8 height apart)
        assert np.abs(played.points()[pair == i] - points).max() < 1e-6 * walk.height()
        speed = horizontal_speed(points, contacts.up_axis, contacts.fps)
        over = (speed > limit) & contacts.planted[x : y + 1]
        weight = np.ones(y - x + 1)
        weight[[0, -1]] = 0.5
        near = (np.abs(speed - limit) < 1e-6 * limit) & contacts.planted[x : y + 1]  # a last bit's flip
        assert abs(value - float((over.sum(axis=1) * weight).sum())) <= near.sum()
    assert got.max() > 0  # some segments do slide past the limit
    assert np.array_equal(costs.cost(a, b), got)  # and the remembered costs are the same


def test_a_slide_budget_is_met_and_the_count_below_is_not(walk):
    ev = keyposer.Evaluator(walk)
    own = ev.evaluate(np.arange(walk.n_frames)).slide
    assert own is not None
    limit_mm = 1.5 * own.original_travel_max * walk.mm_per_unit
    r = keyposer.extract(walk, "near-optimal", max_error=f"slide:{limit_mm:.3f}mm")
    limit = r.budget_search.limits[0]
    assert ev.bounded(r.keyframes, ("slide",))[0] <= limit
    tried = dict(r.budget_search.tried)
    assert tried[r.count - 1][0] > limit


def test_a_slide_budget_below_the_originals_own_travel_is_refused_not_met_by_every_frame(walk):
    """Every frame a key plays the original, whose own contacts travel: a bound under that is met by
    no key-frames (it returned every frame as keys, silently); the bound at that travel is met."""
    from keyposer.errors import MotionFileError

    own = keyposer.Evaluator(walk).evaluate(np.arange(walk.n_frames)).slide
    assert own is not None and own.original_travel_max > 0
    below = 0.5 * own.original_travel_max * walk.mm_per_unit
    with pytest.raises(
        MotionFileError, match=r"slide:.*mm: the original's own .* travels .* frames \d+ to \d+"
    ):
        keyposer.extract(walk, max_error=f"slide:{below:.4f}mm")
    at = keyposer.extract(walk, max_error=f"slide:{1.001 * own.original_travel_max:.6f}")
    assert at.count < walk.n_frames


def test_the_cli_reports_foot_slide_and_takes_contacts_keep(data, tmp_path):
    from click.testing import CliRunner

    from keyposer.cli import main

    keys = tmp_path / "k.json"
    run = CliRunner().invoke(main, ["extract", str(data / WALK), "--contacts", "keep", "-o", str(keys)])
    assert run.exit_code == 0, run.output
    run = CliRunner().invoke(main, ["evaluate", str(data / WALK), str(keys)])
    assert run.exit_code == 0 and "foot_slide" in run.output and "contacts: worst travel" in run.output
    run = CliRunner().invoke(main, ["extract", str(data / WALK), "--max-error", "joint:1cm,bogus:3"])
    assert run.exit_code == 2 and "unknown kind 'bogus'" in run.output


def test_the_report_and_summary_carry_the_contacts(walk, tmp_path):
    import csv

    from keyposer.report import write_report

    write_report(walk, tmp_path, keyposer.Request("near-optimal"), with_others=False)
    assert (tmp_path / "error.png").stat().st_size > 0
    row = next(csv.DictReader((tmp_path / "summary.csv").open()))
    assert int(row["contacts"]) > 0
    assert float(row["slide_speed_p95_mm_per_s"]) > float(row["original_slide_speed_p95_mm_per_s"]) > 0
    assert float(row["max_angle_error_deg"]) > 0


def test_holds_keep_a_key_at_each_end_of_a_still_stretch(data):
    from keyposer.holds import find_holds

    motion = keyposer.load(data / "other_asfamc__nabirdinani_Motion-Capture/Forrest.Running.AMC")
    holds = find_holds(motion)
    assert holds and holds[-1][1] == motion.n_frames - 1  # the runner stops and stands
    (a, b) = holds[-1]
    ev = keyposer.Evaluator(motion)
    free = keyposer.extract(motion, "near-optimal", ratio=0.02)
    kept = keyposer.extract(motion, "near-optimal", ratio=0.02, holds="keep")
    assert {a, b} <= set(kept.keyframes.tolist()) and not {a, b} <= set(free.keyframes.tolist())
    assert any("--holds keep" in n for n in kept.notes) and kept.request.to_dict()["holds"] == "keep"
    still = slice(a, b + 1)
    assert np.nanmean(ev.evaluate(kept.keyframes).per_frame[still]) < 0.1 * np.nanmean(
        ev.evaluate(free.keyframes).per_frame[still]
    )


def test_the_plain_definition_is_near_the_floor_and_slow():
    from keyposer.contacts import plain_planted

    fps, height, n = 100.0, 1.0, 200
    track = np.zeros((n, 2, 3))  # two points, Y up
    track[:, 0, 0] = np.linspace(0, 0.05, n)  # 0.025 H/s along the floor: planted
    track[:, 1, 0] = np.linspace(0, 0.4, n)  # 0.2 H/s: too fast
    track[100:, 0, 1] = 0.05  # then lifted 5% of H above its floor
    planted = plain_planted(track, up=1, fps=fps, height=height)
    assert planted[:99, 0].all() and not planted[101:, 0].any()
    assert not planted[:, 1].any()
    assert not plain_planted(track, 1, fps, 0.0).any()  # no height: no contact


PLAIN_FAILED = (
    "cmu_asfamc__SheffieldML_GPmat/35_01.amc"  # keys for the detector alone slid 2x by the plain one
)


def test_contacts_keep_holds_feet_by_the_detector_and_by_the_plain_definition(data):
    motion = keyposer.load(data / PLAIN_FAILED)
    ev = keyposer.Evaluator(motion)
    free = keyposer.extract(motion, "near-optimal")
    kept = keyposer.extract(motion, "near-optimal", contacts="keep")
    before, after = ev.evaluate(free.keyframes).slide, ev.evaluate(kept.keyframes).slide
    assert before is not None and after is not None and after.plain_samples > 0
    assert before.plain_speed_p95 > 1.5 * before.plain_original_speed_p95  # the problem is real here
    assert after.speed_p95 <= 1.5 * after.original_speed_p95
    assert after.plain_speed_p95 <= 1.5 * after.plain_original_speed_p95
    assert kept.count <= 1.2 * free.count  # (a median of 1.09x on the shared walks: make bench)
    slide = ev.evaluate(kept.keyframes).to_dict()["foot_slide"]
    assert (
        slide["plain_speed_p95_mm_per_s"] > 0 and "0.1 body heights per second" in slide["plain_definition"]
    )


def _short_walk_goal(walk, frames=40):
    from keyposer.constraints.contacts import ContactGoal

    clip = walk[:frames]
    return clip, ContactGoal(clip, keyposer.Evaluator(clip))


def test_the_slide_table_holds_each_segments_cost_and_its_work_the_frames_played(walk):
    """``SlideCosts.table``: ``t[a, L-1]`` is ``cost(a, a + L)``, ``inf`` past the last frame;
    ``table_work`` counts the frames of the segments with a planted sample in them."""
    from keyposer.objectives.slide import SlideCosts

    clip, goal = _short_walk_goal(walk)
    n, G = clip.n_frames, 12
    fresh = SlideCosts(clip, goal.contacts, [(g.planted, g.limit) for g in goal.limits])
    table = fresh.table(G)
    for L in range(1, G + 1):
        a = np.arange(n - L)
        assert np.array_equal(table[a, L - 1], goal.slide.cost(a, a + L))
        assert np.isinf(table[n - L :, L - 1]).all()
    planted = fresh.planted.sum(axis=1)
    busy = sum(L + 1 for L in range(1, G + 1) for a in range(n - L) if planted[a : a + L + 1].sum() > 0)
    assert fresh.table_work(G) == busy and 0 < busy < sum((n - L) * (L + 1) for L in range(1, G + 1)) + 1
    assert (table[np.isfinite(table)] > 0).any()


def test_the_slide_in_the_objective_is_the_exact_optimum_on_a_short_take(walk, monkeypatch):
    """``Refiner.refine`` on a short take: the keys of least proxy plus weighted slide of every key
    set at the count with gaps within the bound (brute force), never worse than the keys given;
    over its budget, the windows' keys."""
    import itertools
    import math

    from keyposer.constraints.contacts import _Weighted
    from keyposer.solvers import windows

    clip, goal = _short_walk_goal(walk)
    n, k = clip.n_frames, 5
    refiner = windows.Refiner(clip)
    term = _Weighted(goal.slide, 100 * refiner.objective(np.array([0, n - 1])) / goal.slide.samples)
    seed = np.round(np.linspace(0, n - 1, k)).astype(np.intp)

    def value(keys):
        keys = np.asarray(keys)
        return refiner.objective(keys) + float(term.cost(keys[:-1], keys[1:]).sum())

    G = max(math.ceil(windows.EXACT_TERM_GAPS * (n - 1) / (k - 1)), int(np.diff(seed).max()))
    best = min(
        value((0, *inner, n - 1))
        for inner in itertools.combinations(range(1, n - 1), k - 2)
        if np.diff((0, *inner, n - 1)).max() <= G
    )
    exact = refiner.refine(seed, term)
    assert len(exact) == k and math.isclose(value(exact), best, rel_tol=1e-9)
    assert (
        value(exact) <= value(seed)
        and goal.slide.cost(exact[:-1], exact[1:]).sum() < goal.slide.cost(seed[:-1], seed[1:]).sum()
    )
    monkeypatch.setattr(windows, "EXACT_TERM_WORK", 0)
    windowed = windows.Refiner(clip).refine(seed, term)
    direct = windows.refine(
        refiner.costs, seed, refiner.max_passes, (), coarse_reach=windows.CONTACT_REACH,
        steps_per_gap=windows.CONTACT_STEPS, term=term, fine_half=windows.CONTACT_FINE_HALF,
    )[0]  # fmt: skip
    assert np.array_equal(windowed, direct)


def test_under_slerp_the_exact_slide_in_the_objective_needs_fewer_keys_than_the_windows(monkeypatch):
    """On this walk the windows' keys with the slide in the objective met the goal within the
    error allowance only at 19 keys (1.12x the own 17); the exact programme's at 18: fewer keys,
    the goal met by both definitions and the mean error within 5% of the own keys'."""
    from corpus import motion_files
    from keyposer.constraints import contacts
    from keyposer.solvers import windows

    walk = next(f for f in motion_files() if f.relative.endswith("35_01.amc"))
    motion = keyposer.load(walk.path, asf=walk.asf)
    ev = keyposer.Evaluator(motion)
    own = keyposer.extract(motion, "near-optimal")
    exact = keyposer.extract(motion, "near-optimal", contacts="keep")
    monkeypatch.setattr(windows, "EXACT_TERM_WORK", 0)
    windowed = keyposer.extract(motion, "near-optimal", contacts="keep")
    assert exact.count < windowed.count
    assert contacts.ContactGoal(motion, ev).met(exact.keyframes, "slerp")
    assert ev.mean_error(exact.keyframes) <= 1.05 * ev.mean_error(own.keyframes)
