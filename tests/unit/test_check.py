import textwrap
from pathlib import Path

import pytest
from support import DONE, PREAMBLE

from alligatr.validation import validate_path, validate_text

HEAD = PREAMBLE + """\
phases:
  start:
    motion: goto_center
    transitions:
      - {to: a, when: drone.in_bounds, focus: rgv_a}
"""


def phase_with(*guards, dests=None, extra=""):
    """A mission whose phase `a` has one transition per guard (to b, c, ... unless given)."""
    dests = dests or [chr(ord("b") + i) for i in range(len(guards))]
    lines = ["  a:", "    motion: goto_center", "    transitions:"]
    for guard, dest in zip(guards, dests, strict=True):
        lines += [f"      - to: {dest}", f"        when: '{guard}'", "        focus: rgv_a"]
    text = HEAD + "\n".join(lines) + "\n"
    for dest in sorted(set(dests)):
        text += (f"  {dest}:\n    motion: {{use: hold}}\n    transitions:\n"
                 f"      - {{to: done, when: mission.elapsed > 1 s}}\n")
    return text + DONE + extra


def codes(text):
    return [d.code for d in validate_text(textwrap.dedent(text), "t.yaml").diagnostics]


def test_the_reference_mission_has_no_diagnostics_at_all():
    result = validate_path("missions/alligatr.yaml")
    assert result.diagnostics == []
    assert result.mission is not None


@pytest.mark.parametrize(
    ("first", "second"),
    [
        ("focus.moving", "focus.coarse_done"),
        ("drone.x < 5 m", "drone.x > 3 m"),
        ("drone.in_bounds", "mission.elapsed > 3 s"),
        ("recently(focus.moving, 2 s)", "focus.lost"),
        ("not focus.lost", "focus.in_view"),
    ],
)
def test_guards_that_can_both_hold_towards_different_phases_are_a_warning(first, second):
    assert codes(phase_with(first, second)) == ["W302"]


@pytest.mark.parametrize(
    ("first", "second"),
    [
        ("focus.moving", "focus.lost"),
        ("focus.stopped", "focus.moving"),
        ("held(focus.speed < 0.2 m/s, 3 s)", "focus.lost"),
        ("drone.x < 3 m", "drone.x >= 3 m"),
        ("drone.x < 1 m", "drone.x > 1 m and drone.x < 2 m"),
        ("focus.coarse_done", "focus.moving and not focus.coarse_done"),
        ("all_localized", "next_target.in_view"),
        ("all_localized", "not rgv_a.localized"),
        ("focus.lost", "focus.in_view"),
        ("rgv_a.localized", "not rgv_a.fine_done"),
    ],
)
def test_exclusive_guards_raise_no_warning(first, second):
    assert codes(phase_with(first, second)) == []


def test_overlapping_guards_towards_the_same_phase_are_fine():
    assert codes(phase_with("focus.moving", "focus.lost or focus.moving", dests=["b", "b"])) == []


def test_a_transition_after_an_always_true_guard_is_shadowed():
    assert codes(phase_with("true", "focus.lost")) == ["W301"]
    assert codes(phase_with("1 m < 2 m", "focus.lost")) == ["W301"]


def test_a_transition_whose_guard_implies_an_earlier_one_can_never_fire():
    assert codes(phase_with("focus.speed < 1 m/s", "focus.speed < 0.5 m/s")) == ["W301"]
    assert codes(phase_with("focus.moving", "focus.lost", "focus.moving and drone.in_band")) == [
        "W301"]


def test_a_tautology_over_signals_shadows_nothing_while_they_can_be_unknown():
    # Both are true whenever drone.x is known; while it is unknown, the later one can fire.
    assert codes(phase_with("drone.x < 3 m or drone.x >= 3 m", "focus.lost")) == ["W302"]
    assert codes(phase_with("focus.speed < 0.2 m/s or focus.speed >= 0.2 m/s",
                            "focus.lost")) == []  # speed is unknown exactly while lost


def test_held_warms_up_so_a_wait_does_not_shadow_what_follows():
    assert codes(phase_with("held(true, 5 s)", "focus.lost")) == ["W302"]


def test_a_condition_compared_with_true_and_false_is_exclusive():
    assert codes(phase_with("focus.lost == true", "focus.lost == false")) == []


def test_a_transition_dead_behind_a_safety_rule_is_reported():
    text = phase_with("not drone.in_bounds", "focus.lost") + (
        "safety:\n  - {name: out, to: done, when: not drone.in_bounds, only: [a]}\n")
    [d] = validate_text(text, "t.yaml").diagnostics
    assert d.code == "W301"
    assert "'out'" in d.message


def test_safety_rules_that_are_always_or_never_true_or_leave_their_destination_warn():
    base = phase_with("focus.lost")
    always = codes(base + "safety:\n  - {name: r, to: done, when: 'true'}\n")
    assert always.count("W304") == 1
    assert set(always) == {"W301", "W304"}  # and every covered phase's own transitions die
    assert codes(base + "safety:\n  - {name: r, to: done, when: '1 s > 2 s'}\n") == ["W303"]
    assert codes(base + "safety:\n  - {name: r, to: b, when: not drone.in_bounds, "
                        "only: [a, b]}\n") == ["W305"]


def test_a_rule_with_both_only_and_except_is_an_error():
    text = phase_with("focus.lost") + (
        "safety:\n  - {name: r, to: b, when: not drone.in_bounds, only: [a], except: [start]}\n")
    assert codes(text) == ["E103"]


def test_guards_with_too_many_combinations_are_left_unanalysed():
    from alligatr.mission.check.analysis import MAX_COMBINATIONS, Analysis
    from alligatr.mission.guards import compile_guard
    from alligatr.mission.signals import SignalTable

    table = SignalTable(["rgv_a"], {})
    ranges = " and ".join(f"(1 m < drone.{a} < 2 m or 3 m < drone.{a} < 4 m)"
                          for a in ("x", "y", "altitude", "home_distance"))
    big = compile_guard(f"rgv_a.stopped and rgv_a.moving and {ranges}", table)
    analysis = Analysis(table, big.logic)
    assert not analysis.decided
    assert not analysis.never_true()  # undecided claims nothing
    small = Analysis(table, compile_guard("rgv_a.stopped and rgv_a.moving", table).logic)
    assert small.decided
    assert small.never_true()
    assert MAX_COMBINATIONS < 10_000


@pytest.mark.parametrize("guard", ["false", "drone.x < 3 m and drone.x > 5 m",
                                   "focus.moving and focus.lost", "focus.lost and focus.in_view",
                                   "1 m > 2 m"])
def test_a_guard_that_can_never_be_true_is_a_warning(guard):
    # A second way out, so that the phase is no trap (E207: the test below).
    assert codes(phase_with(guard, "mission.elapsed > 1 s")) == ["W303"]


def test_the_warning_points_at_the_later_guard_and_notes_the_earlier():
    text = phase_with("focus.moving", "focus.coarse_done")
    [d] = validate_text(text, "t.yaml").diagnostics
    assert (d.span.line, d.span.col) == (20, 16)
    assert (d.related[0].span.line, d.related[0].span.col) == (17, 16)


def test_a_phase_with_no_way_to_finish_is_an_error():
    text = HEAD + """\
  a:
    motion: goto_center
    transitions:
      - {to: trap, when: drone.in_bounds, focus: rgv_a}
      - {to: done, when: joint_done}
  trap:
    motion: goto_center
    transitions:
      - {to: a, when: drone.in_bounds}
      - {to: pit, when: focus.lost}
  pit:
    motion: goto_center
    transitions:
      - {to: pit2, when: focus.lost}
  pit2:
    motion: goto_center
    transitions:
      - {to: pit, when: focus.lost}
""" + DONE
    result = validate_text(text, "t.yaml")
    assert sorted((d.code, d.span.line) for d in result.diagnostics
                  if d.code.startswith("E")) == [("E207", 23), ("E207", 27)]
    assert result.mission is None


def test_unreachable_and_safety_only_phases_are_warnings():
    text = HEAD + """\
  a:
    motion: goto_center
    transitions:
      - {to: done, when: joint_done, focus: rgv_a}
  island:
    motion: goto_center
    transitions:
      - {to: done, when: joint_done}
  waiting:
    motion: goto_center
""" + DONE + """\
safety:
  - {name: back, to: a, when: drone.in_bounds, only: [waiting]}
"""
    text = text.replace("      - {to: done, when: joint_done, focus: rgv_a}",
                        "      - {to: done, when: joint_done, focus: rgv_a}\n"
                        "      - {to: waiting, when: not joint_done}")
    assert sorted(codes(text)) == ["W201", "W202"]


def test_a_phase_that_reads_the_focus_before_one_is_set_is_a_warning():
    text = HEAD + """\
  a:
    motion: goto_center
    transitions:
      - {to: b, when: drone.in_bounds}
  b:
    motion: goto_center
    transitions:
      - {to: done, when: focus.lost}
""" + DONE
    text = text.replace("{to: a, when: drone.in_bounds, focus: rgv_a}", "{to: a, when: true}")
    [d] = validate_text(text, "t.yaml").diagnostics
    assert d.code == "W203"
    assert "'b'" in d.message


def test_a_final_phase_with_transitions_is_an_error():
    text = HEAD + """\
  a:
    motion: goto_center
    transitions:
      - {to: done, when: joint_done}
  done:
    motion: {use: return_home, altitude: 30 ft}
    transitions:
      - {to: a, when: drone.in_bounds}
"""
    assert codes(text) == ["E206"]


def test_a_phase_flying_a_primitive_that_follows_the_focus_needs_one():
    text = HEAD.replace("{to: a, when: drone.in_bounds, focus: rgv_a}",
                        "{to: a, when: drone.in_bounds}") + """\
  a:
    motion: {use: orbit, radius: 15 ft, speed: 2 m/s, altitude: 40 ft}
    transitions:
      - {to: done, when: joint_done}
""" + DONE
    [d] = validate_text(text, "t.yaml").diagnostics
    assert d.code == "W203"
    assert "flies orbit, which follows the focus" in d.message
    assert codes(text.replace("{to: a, when: drone.in_bounds}",
                              "{to: a, when: drone.in_bounds, focus: rgv_b}")) == []


def test_a_schema_error_does_not_hide_guard_and_plugin_mistakes():
    text = Path("missions/alligatr.yaml").read_text(encoding="utf-8")
    text = text.replace("mission: alligatr\n", "mission: alligatr\ncolour: red\n", 1)
    text = text.replace("when: focus.lost\n", "when: focus.lostt\n", 1)
    text = text.replace("{use: orbit,", "{use: orbitt,", 1)
    result = validate_text(text, "m.yaml")
    assert sorted(d.code for d in result.diagnostics) == ["E101", "E301", "E400"]
    e301 = next(d for d in result.diagnostics if d.code == "E301")
    assert e301.hint == "did you mean 'focus.lost'?"
    assert result.mission is None


# -- the signals' ranges (issue 13, item 9) ---------------------------------------------------


@pytest.mark.parametrize(
    ("guard", "verdict"),
    [
        ("drone.battery < 20", "always"),  # 20 % is 0.2
        ("drone.battery <= 1", "always"),
        ("drone.battery > 1", "never"),
        ("drone.heading > 400 deg", "never"),
        ("drone.heading >= 360 deg", "never"),  # wrapped to [0, 360 deg)
        ("drone.speed < 0 m/s", "never"),
        ("focus.distance >= 0 m", "always"),
        ("targets_in_view > 2", "never"),  # this mission has two targets
        ("mission.elapsed > 9 min", "never"),  # the time limit is 8 min
        ("phase.elapsed >= 0 s", "always"),
    ],
)
def test_a_comparison_its_signals_range_decides_is_a_warning(guard, verdict):
    diags = [d for d in validate_text(phase_with(guard), "t.yaml").diagnostics
             if d.code == "W306"]
    assert [d.message.split(":")[0] for d in diags] == [f"{guard} is {verdict} true"]


@pytest.mark.parametrize("guard", ["drone.battery < 0.2", "drone.heading > 350 deg",
                                   "drone.heading > 0 deg and drone.battery > 0",
                                   "targets_in_view >= 2", "mission.elapsed > 7 min",
                                   "mission.elapsed >= limits.mission_time",
                                   "held(drone.in_bounds, 7 min)"])
def test_a_comparison_within_the_range_is_no_warning(guard):
    assert "W306" not in codes(phase_with(guard))


def test_a_never_true_comparison_is_said_once_not_again_as_a_never_true_guard():
    found = codes(phase_with("drone.heading > 400 deg", "drone.in_bounds"))
    assert "W306" in found
    assert "W303" not in found


def test_ranges_decide_overlaps_too():
    # Both can be true if the heading could exceed 360 deg; it cannot, so no overlap.
    assert "W302" not in codes(phase_with("drone.heading < 10 deg",
                                          "drone.heading > 370 deg or drone.in_bounds and "
                                          "drone.heading < 5 deg and drone.battery > 2"))


def test_held_for_longer_than_the_time_limit_never_fires():
    diags = validate_text(phase_with("held(drone.in_bounds, 1e9 s)", "drone.x > 1 m"),
                          "t.yaml").diagnostics
    w306 = [d for d in diags if d.code == "W306"]
    assert len(w306) == 1
    assert "the time limit ends the mission after 480 s" in w306[0].message


def test_a_phase_whose_only_exit_is_false_is_a_trap():
    text = phase_with("false")
    found = codes(text)
    assert "E207" in found
    e207 = {d.message for d in validate_text(text, "t.yaml").diagnostics if d.code == "E207"}
    assert "no final phase can be reached from 'a' except by the time limit; its transition "\
        "to 'b' can never fire" in e207


# -- the analysis of large phases: exact where it runs, bounded, and says where it stops -------

def widening(n, dests=("b", "c")):
    """Phase `a` with n transitions whose guards all overlap: drone.x < 1 m, < 2 m, ..."""
    return phase_with(*(f"drone.x < {i + 1} m" for i in range(n)),
                      dests=[dests[i % len(dests)] for i in range(n)])


def counting_analyses(monkeypatch):
    """Count the analyses made and the assignments they enumerate."""
    from alligatr.mission.check import transitions

    counts = {"analyses": 0, "assignments": 0}

    class Counting(transitions.Analysis):
        def __init__(self, *args, **kwargs):
            counts["analyses"] += 1
            super().__init__(*args, **kwargs)

        def assignments(self, **kwargs):
            for values in super().assignments(**kwargs):
                counts["assignments"] += 1
                yield values

    monkeypatch.setattr(transitions, "Analysis", Counting)
    return counts


def test_a_phase_of_400_overlapping_transitions_is_analysed_with_bounded_work(monkeypatch):
    from alligatr.mission.check.transitions import MAX_OVERLAPS

    counts = counting_analyses(monkeypatch)
    found = validate_text(widening(400), "t.yaml").diagnostics
    # Every pair overlaps: 40,000 analyses of pairs alone, each with its enumeration, before.
    assert counts["analyses"] < 2_000
    assert counts["assignments"] < 200_000
    assert [d.code for d in found].count("W302") == MAX_OVERLAPS
    [stop] = [d for d in found if d.code == "W307" and "overlapping" in d.message]
    assert stop.message.startswith(f"phase 'a' has more than {MAX_OVERLAPS} pairs of "
                                   "overlapping guards")
    assert (stop.span.line, stop.span.col) == (13, 3)  # the phase


def test_where_a_phase_uses_its_steps_the_analysis_says_so_and_goes_on_with_the_next(
        monkeypatch):
    from alligatr.mission.check import transitions

    monkeypatch.setattr(transitions, "PHASE_STEPS", 3_000)
    # Mutually exclusive ranges of one signal: no overlap stops the search early.
    text = phase_with(*(f"drone.x > {i} m and drone.x < {i + 1} m" for i in range(60)),
                      dests=["b", "c"] * 30)
    found = validate_text(text, "t.yaml").diagnostics
    [stop] = [d for d in found if d.code == "W307"]
    assert stop.message.startswith("the guard analysis of phase 'a' stopped at its limit of "
                                   "3,000 steps, at its transition to ")
    assert "it and the ones after it were not checked for shadowing or overlaps" in stop.message
    place, total = map(int, stop.message.split("(")[1].split(")")[0].split(" of "))
    assert total == 61  # the time limit first, then the phase's own
    assert 1 < place < total
    assert stop.span.line == 17 + 3 * (place - 2)  # at that transition's guard
    # Phases after it are still analysed: one of them overlaps here.
    text = text.replace("      - {to: done, when: mission.elapsed > 1 s}\n",
                        "      - {to: done, when: mission.elapsed > 1 s}\n"
                        "      - {to: a, when: drone.in_band}\n", 1)
    assert "W302" in [d.code for d in validate_text(text, "t.yaml").diagnostics]


def test_where_the_mission_uses_its_steps_the_phases_after_it_are_named(monkeypatch):
    from alligatr.mission.check import transitions

    monkeypatch.setattr(transitions, "ANALYSIS_STEPS", 3_000)
    text = phase_with(*(f"drone.x > {i} m and drone.x < {i + 1} m" for i in range(60)),
                      dests=["b", "c"] * 30)
    [stop] = [d for d in validate_text(text, "t.yaml").diagnostics if d.code == "W307"]
    assert stop.message.startswith("the guard analysis stopped at the mission's limit of 3,000 "
                                   "steps, in phase 'a' at its transition to ")
    assert stop.message.endswith(", nor the 3 phases after it")  # b, c and done


def test_guards_on_unrelated_signals_overlap_even_where_together_they_are_too_large():
    # Each is small enough to enumerate alone; together, 3^12 combinations: no longer left out.
    first = " and ".join(f"not rgv_a.{s}" for s in ("lost", "moving", "stopped", "in_view",
                                                   "seen", "coarse_done"))
    second = " and ".join(f"drone.{s}" for s in ("in_band", "in_bounds", "in_field", "armed",
                                                "guided")) + " and joint_done"
    assert codes(phase_with(first, second)) == ["W302"]


def test_an_interval_narrower_than_a_millionth_is_not_taken_for_empty():
    assert codes(phase_with("drone.x > 1 m and drone.x < 1.0000005 m")) == []
    # (a second way out, so that the phase is no trap, E207)
    assert codes(phase_with("drone.x > 1 m and drone.x < 1 m", "mission.elapsed > 1 s")) == [
        "W303"]


ATOMS = ["focus.lost", "focus.moving", "focus.coarse_done", "drone.in_band", "all_localized",
         "next_target.in_view", "rgv_a.localized", "rgv_b.lost", "drone.x < 3 m",
         "drone.x >= 3 m", "drone.x > 5 m", "focus.speed < 0.2 m/s", "held(focus.moving, 2 s)",
         "true", "false"]


def _guards():
    from hypothesis import strategies as st

    leaf = st.sampled_from(ATOMS)
    return st.recursive(leaf, lambda inner: st.one_of(
        st.builds(lambda a: f"not ({a})", inner),
        st.builds(lambda a, b, op: f"({a}) {op} ({b})", inner, inner,
                  st.sampled_from(["and", "or"]))), max_leaves=3)


def _reference(mission):
    """The analysis as it was: each guard enumerated with every earlier one, pair by pair."""
    from alligatr.mission.check.analysis import Analysis
    from alligatr.mission.signals import SignalTable

    table = SignalTable(mission.targets, {})
    found = set()
    for rule in mission.safety:
        sample = next(t for ts in mission.safety_transitions.values() for t in ts
                      if t.name == rule.name)
        if Analysis(table, sample.guard.logic).never_true():
            found.add(("W303", rule.guard_span))
    for phase in mission.phases.values():
        ordered = mission.transitions_from(phase.name)
        dead = set()
        for j, t in enumerate(ordered):
            if t.safety:
                continue
            alone = Analysis(table, t.guard.logic)
            if alone.decided and alone.never_true():
                found.add(("W303", t.guard_span))
                dead.add(j)
                continue
            together = Analysis(table, t.guard.logic, *(e.guard.logic for e in ordered[:j]))
            if j and together.decided and not together.first_alone():
                found.add(("W301", t.guard_span))
                dead.add(j)
        own = [(j, t) for j, t in enumerate(ordered) if not t.safety]
        for k, (i, first) in enumerate(own):
            for j, second in own[k + 1:]:
                if first.dest == second.dest or i in dead or j in dead:
                    continue
                if Analysis(table, first.guard.logic, second.guard.logic).both_true():
                    found.add(("W302", second.guard_span))
    return found


def test_the_analysis_finds_what_enumerating_every_guard_together_finds():
    from hypothesis import HealthCheck, assume, given, settings
    from hypothesis import strategies as st

    from alligatr.mission.check.analysis import Analysis
    from alligatr.mission.signals import SignalTable

    @settings(max_examples=150, deadline=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
    @given(guards=st.lists(_guards(), min_size=2, max_size=4),
           dests=st.lists(st.sampled_from(["b", "c"]), min_size=4, max_size=4),
           rule=st.one_of(st.none(), _guards()))
    def check(guards, dests, rule):
        extra = "" if rule is None else (
            f"safety:\n  - {{name: r, to: done, when: '{rule}', only: [a]}}\n")
        result = validate_text(phase_with(*guards, dests=dests[:len(guards)], extra=extra),
                               "t.yaml")
        assume(result.mission is not None)
        mission = result.mission
        table = SignalTable(mission.targets, {})
        logics = [t.guard.logic for t in mission.transitions_from("a")]
        assume(Analysis(table, *logics).decided)  # the old way could decide every question
        found = {(d.code, d.span) for d in result.diagnostics if d.code in ("W301", "W302",
                                                                           "W303")}
        assert found == _reference(mission)

    check()
