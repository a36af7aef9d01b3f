"""The frames' order apart from the model (FrameSequencer, docs/online.md): hand-made streams, each outcome worked
out from the rules by hand — what is stepped, over how long, and what is counted."""

from __future__ import annotations

import numpy as np

from energyopt.online import MAX_GAP_S, Frame, FrameSequencer

BUS = 0.002


def _frame(sequence: int, time_s: float) -> Frame:
    return Frame(sequence, time_s, np.zeros(1, dtype=int), np.zeros(1, dtype=int), np.zeros((1, 4)), np.zeros((1, 3)),
                 np.zeros((0, 2)))


def _run(frames: list[tuple[int, float]]):
    counted: dict[str, int] = {}
    sequencer = FrameSequencer(BUS, lambda kind, n: counted.__setitem__(kind, counted.get(kind, 0) + n))
    stepped = []
    for sequence, time_s in frames:
        for frame, dt in sequencer.order(_frame(sequence, time_s)):
            stepped.append((frame.sequence, round(dt, 9)))
            sequencer.stepped(frame)
    sequencer.finish()
    return stepped, counted


def test_a_clean_stream_steps_every_frame_over_its_own_time():
    stepped, counted = _run([(0, 0.002), (1, 0.004), (2, 0.006)])
    assert stepped == [(0, BUS), (1, 0.002), (2, 0.002)] and counted == {}


def test_a_duplicate_is_counted_and_not_stepped():
    stepped, counted = _run([(0, 0.002), (1, 0.004), (1, 0.004), (2, 0.006)])
    assert [s for s, _ in stepped] == [0, 1, 2] and counted == {"duplicate": 1}


def test_lost_frames_are_counted_missing_and_the_next_spans_them():
    stepped, counted = _run([(0, 0.002), (3, 0.008)])
    assert stepped == [(0, BUS), (3, 0.006)] and counted == {"missing": 2}


def test_a_frame_off_the_line_is_held_and_counted_out_of_order_by_the_next():
    # 7 jumps back in time: held; 2 continues 1's line, so 7 was out of order; nothing missing between 1 and 2
    stepped, counted = _run([(0, 0.002), (1, 0.004), (7, 0.001), (2, 0.006)])
    assert [s for s, _ in stepped] == [0, 1, 2] and counted == {"out_of_order": 1}


def test_two_frames_on_a_new_line_are_a_resynchronisation():
    # the machine restarted: sequence 100.. at time 50 s; the first is held, the second confirms the new line
    stepped, counted = _run([(0, 0.002), (1, 0.004), (100, 50.0), (101, 50.002)])
    assert stepped == [(0, BUS), (1, 0.002), (100, BUS), (101, 0.002)] and counted == {"resync": 1}


def test_a_long_pause_is_held_through_not_run_through():
    # the machine away 1.5 s, its sequence running on (1000 frames): one gap, stepped over one bus cycle, and the
    # frames it did not send during the pause are not "missing"
    stepped, counted = _run([(0, 0.002), (1000, 0.002 + 1.5 * MAX_GAP_S)])
    assert stepped == [(0, BUS), (1000, BUS)] and counted == {"gap": 1}


def test_a_frame_later_than_its_sequence_step_allows_is_off_the_line():
    stepped, counted = _run([(0, 0.002), (1, 0.004), (2, 0.004 + 0.9 * MAX_GAP_S), (3, 0.004 + 2.5 * MAX_GAP_S)])
    # 2: within MAX_GAP_S: run through; 3 comes 1.6 MAX_GAP_S later, beyond what one sequence step allows
    # (MAX_GAP_S + 2 bus cycles): held, and out of order when the stream ends
    assert stepped == [(0, BUS), (1, 0.002), (2, round(0.9 * MAX_GAP_S, 9))] and counted == {"out_of_order": 1}


def test_sequence_numbers_wrap_around():
    top = 2 ** 32 - 1
    stepped, counted = _run([(top - 1, 0.002), (top, 0.004), (0, 0.006), (1, 0.008)])
    assert [s for s, _ in stepped] == [top - 1, top, 0, 1] and counted == {}


def test_a_refused_datagram_is_not_counted_missing():
    counted: dict[str, int] = {}
    sequencer = FrameSequencer(BUS, lambda kind, n: counted.__setitem__(kind, counted.get(kind, 0) + n))
    for frame, _ in sequencer.order(_frame(0, 0.002)):
        sequencer.stepped(frame)
    sequencer.refused("not_finite", 1)                 # sequence 1 arrived, but could not be used
    assert [f.sequence for f, _ in sequencer.order(_frame(2, 0.006))] == [2]
    assert counted == {"not_finite": 1}                # not "missing": it came
