"""The motion card's CAN codec: round trips, configuration, and every way a frame is refused."""

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ipcs_card.protocol import (
    BAD_FRAME_TYPE,
    BAD_VALUE,
    COUNT_JUMP,
    COUNTER_JUMP,
    DUPLICATE,
    ERROR_FRAME,
    INCOMPLETE_SAMPLE,
    INCONSISTENT_SAMPLE,
    MALFORMED,
    STALE,
    UNKNOWN_ID,
    WRONG_DLC,
    WRONG_NODE,
    CardDecoder,
    CardEncoder,
    CardProtocolConfig,
    CardProtocolError,
    CardState,
    CommandFlags,
    DacCommand,
    EncoderSample,
    FaultCode,
    FaultReport,
    Heartbeat,
    NmtCommand,
    NmtRequest,
    PcDecoder,
    PcEncoder,
    SampleStatus,
    SyncTick,
)

CONFIG = CardProtocolConfig()


def int32(value):
    """What a card with 32-bit hardware counters holds for a true count."""
    return ((value + 2 ** 31) % 2 ** 32) - 2 ** 31


def feed(decoder, frames):
    return [r for r in (decoder.decode(f) for f in frames) if r is not None]


def sample(counter, counts, status=0, config=CONFIG):
    return CardEncoder(config).sample_frames(counter, counts, status)


# -- configuration ------------------------------------------------------------

def test_defaults_are_canopen_predefined_set_for_node_1():
    c = CardProtocolConfig()
    assert (c.sample_xy_id, c.sample_angles_id, c.command_id, c.heartbeat_id, c.fault_id) == \
        (0x180 + 1, 0x280 + 1, 0x200 + 1, 0x700 + 1, 0x080 + 1)
    assert c.sample_dlc == 8


def test_from_mapping_derives_ids_from_node_and_takes_overrides():
    c = CardProtocolConfig.from_mapping({"node_id": 5, "command_id": 0x300, "byte_order": "big"})
    assert c.sample_xy_id == 0x185 and c.heartbeat_id == 0x705 and c.command_id == 0x300
    assert c.byte_order == "big"
    assert CardProtocolConfig.from_mapping(None) == CardProtocolConfig()


@pytest.mark.parametrize("mapping, key", [
    ({"command_ID": 1}, "command_ID"),
    ({"command_id": 0x800}, "command_id"),
    ({"node_id": 0}, "node_id"),
    ({"node_id": 1.0}, "node_id"),
    ({"heartbeat_id": 0x181}, "heartbeat_id"),          # collides with sample_xy_id
    ({"byte_order": "middle"}, "byte_order"),
    ({"count_bytes": 4}, "count_bytes"),
    ({"sample_rate_hz": 0}, "sample_rate_hz"),
    ({"max_sample_gap": 0}, "max_sample_gap"),
    ({"dac_code_limit": 40000}, "dac_code_limit"),
])
def test_from_mapping_names_the_bad_key(mapping, key):
    with pytest.raises(CardProtocolError, match=f"'{key}'"):
        CardProtocolConfig.from_mapping(mapping)


def test_from_mapping_rejects_a_non_mapping():
    with pytest.raises(CardProtocolError, match="expected a mapping"):
        CardProtocolConfig.from_mapping([1, 2])


# -- samples: card -> PC ------------------------------------------------------

def test_sample_round_trip_keeps_counts_counter_and_status():
    pc = PcDecoder()
    status = SampleStatus.ENABLED | SampleStatus.LIMIT_Y
    (result,) = feed(pc, sample(7, [-5, 120000, 360, -360], status))
    assert result == EncoderSample(7, -5, 120000, 360, -360, status, gap=0)
    assert result.counts == (-5, 120000, 360, -360)


def test_halves_may_arrive_in_either_order():
    first, second = sample(3, [1, 2, 3, 4])
    assert feed(PcDecoder(), [second, first])[0].counts == (1, 2, 3, 4)


@given(st.lists(st.tuples(*[st.integers(-4000, 4000)] * 2, *[st.integers(-360, 360)] * 2), min_size=1, max_size=60),
       st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 255))
@settings(max_examples=60, deadline=None)
def test_counts_unwrap_across_wire_and_int32_wrap(steps, start, counter0):
    """True counts near the card's int32 wrap come out continuous (offset by the first reading)."""
    pc = PcDecoder()
    true = [start] * 4
    frames = []
    for k, step in enumerate(steps):
        true = [t + s for t, s in zip(true, step, strict=True)]
        frames += sample((counter0 + k) & 0xFF, [int32(t) for t in true])
    out = feed(pc, frames)
    assert len(out) == len(steps) and pc.rejected_total == 0
    # The first reading is only known modulo the wire's 2^24: it is taken as the signed value nearest zero.
    first_true = [start + s for s in steps[0]]
    first_wire = [((int32(v) + 2 ** 23) % 2 ** 24) - 2 ** 23 for v in first_true]
    assert out[0].counts == tuple(first_wire)
    deltas = [tuple(b - a for a, b in zip(p.counts, q.counts, strict=True)) for p, q in zip(out, out[1:])]
    assert deltas == [tuple(s) for s in steps[1:]]


@pytest.mark.parametrize("changes", [{"byte_order": "big"}, {"count_bytes": 2}, {"node_id": 9}])
def test_round_trip_with_other_layouts(changes):
    config = CardProtocolConfig.from_mapping(changes)
    pc = PcDecoder(config)
    out = feed(pc, sample(0, [-300, 301, -7, 8], config=config) + sample(1, [-250, 351, -5, 6], config=config))
    assert [o.counts for o in out] == [(-300, 301, -7, 8), (-250, 351, -5, 6)]
    assert pc.rejected_total == 0


def test_small_counter_gap_is_accepted_and_the_loss_counted():
    pc = PcDecoder()
    out = feed(pc, sample(254, [0] * 4) + sample(2, [10] * 4))    # 255, 0, 1 lost across the wrap
    assert [o.gap for o in out] == [0, 3] and pc.lost_samples == 3 and pc.rejected_total == 0


def test_duplicate_stale_and_far_counters_are_rejected_then_resynced():
    pc = PcDecoder()
    frames = (sample(10, [0] * 4) + sample(10, [0] * 4)           # duplicate
              + sample(9, [0] * 4)                               # behind: stale, becomes the reference
              + sample(10, [1] * 4)                              # one after the stale one: accepted
              + sample(10 + CONFIG.max_sample_gap + 2, [2] * 4)  # too far ahead
              + sample(10 + CONFIG.max_sample_gap + 3, [3] * 4))
    out = feed(pc, frames)
    assert [o.counter for o in out] == [10, 10, 10 + CONFIG.max_sample_gap + 3]
    assert pc.rejected == {DUPLICATE: 1, STALE: 1, COUNTER_JUMP: 1}


def test_encoder_jump_beyond_physical_speed_is_rejected():
    pc = PcDecoder()
    c = CONFIG
    out = feed(pc, sample(0, [0] * 4) + sample(1, [c.max_cart_count_step, 0, c.max_angle_count_step, 0])
               + sample(2, [c.max_cart_count_step, 0, 2 * c.max_angle_count_step + 1, 0])
               + sample(3, [c.max_cart_count_step, 0, 2 * c.max_angle_count_step + 1, 0]))
    assert [o.counter for o in out] == [0, 1, 3]    # 2 rejected, then the new reference
    assert out[-1].theta == 2 * c.max_angle_count_step + 1
    assert pc.rejected == {COUNT_JUMP: 1}


def test_step_allowance_grows_with_lost_samples():
    pc = PcDecoder()
    out = feed(pc, sample(0, [0] * 4) + sample(3, [3 * CONFIG.max_cart_count_step, 0, 0, 0]))
    assert len(out) == 2 and out[1].gap == 2


def test_half_samples_that_do_not_pair_are_counted():
    pc = PcDecoder()
    xy5, ang5 = sample(5, [0] * 4)
    xy6, ang6 = sample(6, [0] * 4)
    xy7, ang7 = sample(7, [0] * 4, status=SampleStatus.ENABLED)
    ang7_other_status = sample(7, [0] * 4, status=0)[1]
    out = feed(pc, [xy5, xy6, ang6,          # xy5 never got its half
                    xy7, ang5,               # halves of different samples: xy7, then ang5, lose their partner
                    xy7, ang7_other_status,  # same counter, different status
                    xy7, ang7])
    assert [o.counter for o in out] == [6, 7]
    assert pc.rejected == {INCOMPLETE_SAMPLE: 3, INCONSISTENT_SAMPLE: 1}


def test_one_stray_half_costs_one_sample_not_all():
    pc = PcDecoder()
    stray = sample(4, [0] * 4)[1]
    frames = [stray]
    for k in range(5, 10):
        frames += sample(k, [0] * 4)
    out = feed(pc, frames)
    assert [o.counter for o in out] == [5, 6, 7, 8, 9]
    assert pc.rejected == {INCOMPLETE_SAMPLE: 1}


def test_reserved_status_bits_are_rejected():
    xy, ang = sample(1, [0] * 4)
    bad = can.Message(arbitration_id=xy.arbitration_id, data=bytes(xy.data[:-1]) + b"\x80", is_extended_id=False)
    pc = PcDecoder()
    assert feed(pc, [bad, ang]) == [] and pc.rejected == {BAD_VALUE: 1}


def test_heartbeat_and_fault_round_trip():
    card, pc = CardEncoder(), PcDecoder()
    out = feed(pc, [card.heartbeat_frame(CardState.ENABLED),
                    card.fault_frame(FaultCode.COMMAND_TIMEOUT, register=0x11, counter=300, info=0xDEADBEEF)])
    assert out == [Heartbeat(CardState.ENABLED), FaultReport(0x8250, 0x11, 300 & 0xFF, 0xDEADBEEF)]


def test_unknown_heartbeat_state_is_rejected():
    pc = PcDecoder()
    assert pc.decode(can.Message(arbitration_id=CONFIG.heartbeat_id, data=[0x42], is_extended_id=False)) is None
    assert pc.rejected == {BAD_VALUE: 1}


# -- commands: PC -> card -----------------------------------------------------

def test_command_round_trip_and_sequence_wrap():
    pc, card = PcEncoder(), CardDecoder()
    pc.next_seq = 254
    out = feed(card, [pc.command_frame(-32767, 32767), pc.command_frame(5, -5), pc.command_frame(0, 0, False)])
    assert out == [DacCommand(-32767, 32767, 254, CommandFlags.OUTPUT_ENABLE),
                   DacCommand(5, -5, 255, CommandFlags.OUTPUT_ENABLE), DacCommand(0, 0, 0, CommandFlags(0))]
    assert card.rejected_total == 0


def test_command_sequence_faults_are_rejected_and_resynced():
    pc, card = PcEncoder(), CardDecoder()
    first = pc.command_frame(1, 1)
    pc.next_seq = 5                                 # 1..4 lost: accepted, counted
    gap = pc.command_frame(2, 2)
    pc.next_seq = 5 + CONFIG.max_sequence_gap + 2   # too far ahead
    far = pc.command_frame(3, 3)
    after_far = pc.command_frame(4, 4)
    out = feed(card, [first, first, gap, first, far, after_far])
    assert [(o.dac_x, o.gap) for o in out] == [(1, 0), (2, 4), (4, 0)]
    assert card.rejected == {DUPLICATE: 1, STALE: 1, COUNTER_JUMP: 1} and card.lost_commands == 4


def test_enable_lets_a_restarted_pc_number_from_anywhere():
    card = CardDecoder()
    old = PcEncoder()
    old.next_seq = 100
    feed(card, [old.command_frame(0, 0)])
    restarted = PcEncoder()
    out = feed(card, [restarted.nmt_frame(NmtCommand.ENABLE), restarted.command_frame(7, 7)])
    assert out == [NmtRequest(NmtCommand.ENABLE, 1), DacCommand(7, 7, 0, CommandFlags.OUTPUT_ENABLE)]


@pytest.mark.parametrize("data", [
    (-32768).to_bytes(2, "little", signed=True) + bytes(2) + bytes([0, 1]),   # beyond the symmetric range
    bytes(4) + bytes([0, 0x02]),                                              # reserved flag
])
def test_out_of_range_commands_are_rejected(data):
    card = CardDecoder()
    assert card.decode(can.Message(arbitration_id=CONFIG.command_id, data=data, is_extended_id=False)) is None
    assert card.rejected == {BAD_VALUE: 1}


def test_nmt_sync_and_their_faults():
    pc, card = PcEncoder(), CardDecoder()
    nmt = CONFIG.nmt_id
    out = feed(card, [pc.sync_frame(), pc.nmt_frame(NmtCommand.ESTOP), pc.nmt_frame(NmtCommand.DISABLE, node_id=0),
                      pc.nmt_frame(NmtCommand.RESET, node_id=2),
                      can.Message(arbitration_id=nmt, data=[0x55, 1], is_extended_id=False)])
    assert out == [SyncTick(), NmtRequest(NmtCommand.ESTOP, 1), NmtRequest(NmtCommand.DISABLE, 0)]
    assert card.rejected == {WRONG_NODE: 1, BAD_VALUE: 1}


def test_without_sync_the_sync_id_is_unknown_and_cannot_be_sent():
    config = CardProtocolConfig.from_mapping({"sync_id": None})
    card = CardDecoder(config)
    assert card.decode(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False)) is None
    assert card.rejected == {UNKNOWN_ID: 1}
    with pytest.raises(CardProtocolError, match="SYNC"):
        PcEncoder(config).sync_frame()


# -- frame-level refusals, both sides -----------------------------------------

def std(arbitration_id, data, **kw):
    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False, **kw)


@pytest.mark.parametrize("decoder_type, msg, reason", [
    (PcDecoder, std(CONFIG.sample_xy_id, bytes(7)), WRONG_DLC),
    (PcDecoder, std(CONFIG.heartbeat_id, bytes(2)), WRONG_DLC),
    (PcDecoder, std(CONFIG.fault_id, bytes(7)), WRONG_DLC),
    (PcDecoder, can.Message(arbitration_id=CONFIG.sample_xy_id, data=bytes(4), dlc=8, is_extended_id=False),
     WRONG_DLC),                                                       # DLC says 8, 4 bytes present
    (PcDecoder, std(0x123, bytes(8)), UNKNOWN_ID),
    (PcDecoder, std(CONFIG.command_id, bytes(6)), UNKNOWN_ID),          # the PC does not decode its own commands
    (PcDecoder, can.Message(arbitration_id=CONFIG.sample_xy_id, data=bytes(8), is_extended_id=True), BAD_FRAME_TYPE),
    (PcDecoder, std(CONFIG.sample_xy_id, None, is_remote_frame=True, dlc=8), BAD_FRAME_TYPE),
    (PcDecoder, std(CONFIG.sample_xy_id, bytes(8), is_fd=True), BAD_FRAME_TYPE),
    (PcDecoder, can.Message(is_error_frame=True), ERROR_FRAME),
    (PcDecoder, None, BAD_FRAME_TYPE),
    (PcDecoder, b"\x01\x81", BAD_FRAME_TYPE),
    (CardDecoder, std(CONFIG.command_id, bytes(5)), WRONG_DLC),
    (CardDecoder, std(CONFIG.nmt_id, bytes(1)), WRONG_DLC),
    (CardDecoder, std(CONFIG.sync_id, bytes(1)), WRONG_DLC),
    (CardDecoder, std(CONFIG.sample_xy_id, bytes(8)), UNKNOWN_ID),
    (CardDecoder, can.Message(is_error_frame=True), ERROR_FRAME),
])
def test_frame_level_refusals(decoder_type, msg, reason):
    decoder = decoder_type()
    assert decoder.decode(msg) is None
    assert decoder.rejected == {reason: 1} and decoder.accepted == 0


def test_encoders_refuse_what_cannot_be_put_on_the_bus():
    card, pc = CardEncoder(), PcEncoder()
    with pytest.raises(CardProtocolError, match="4 integers"):
        card.sample_frames(0, [0, 0, 0])
    with pytest.raises(CardProtocolError, match="4 integers"):
        card.sample_frames(0, [0, 0, 0, 0.5])
    with pytest.raises(CardProtocolError, match="status"):
        card.sample_frames(0, [0] * 4, status=0x40)
    with pytest.raises(CardProtocolError, match="dac_x"):
        pc.command_frame(32768, 0)
    with pytest.raises(CardProtocolError, match="dac_y"):
        pc.command_frame(0, 1.5)
    with pytest.raises(CardProtocolError, match="fault frame"):
        card.fault_frame(0x10000)


# -- fuzzing: nothing raises, everything is accounted for ----------------------

KNOWN_IDS = [CONFIG.nmt_id, CONFIG.sync_id, CONFIG.sample_xy_id, CONFIG.sample_angles_id, CONFIG.command_id,
             CONFIG.heartbeat_id, CONFIG.fault_id]
frames = st.builds(
    lambda arbitration_id, extended, remote, error, fd, data, dlc: can.Message(
        arbitration_id=arbitration_id, is_extended_id=extended, is_remote_frame=remote, is_error_frame=error,
        is_fd=fd, data=data, dlc=dlc),
    arbitration_id=st.one_of(st.sampled_from(KNOWN_IDS), st.integers(0, 0x1FFFFFFF)),
    extended=st.booleans(), remote=st.booleans(), error=st.booleans(), fd=st.booleans(),
    data=st.binary(max_size=64), dlc=st.one_of(st.none(), st.integers(0, 15)))
# Frames on the right ID with the right length, to get past the screening into the decoding.
plausible = st.builds(
    lambda arbitration_id, data: can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False),
    st.sampled_from(KNOWN_IDS), st.binary(min_size=0, max_size=8))
anything = st.one_of(frames, plausible, plausible, st.none(), st.integers(), st.binary())


@given(st.lists(anything, max_size=40))
@settings(max_examples=300, deadline=None)
def test_fuzzed_input_never_raises_and_is_always_accounted_for(messages):
    for decoder in (PcDecoder(), CardDecoder()):
        sample_ids = {CONFIG.sample_xy_id, CONFIG.sample_angles_id} if isinstance(decoder, PcDecoder) else set()
        for msg in messages:
            accepted, rejected = decoder.accepted, decoder.rejected_total
            result = decoder.decode(msg)
            if result is not None:
                assert (decoder.accepted, decoder.rejected_total) == (accepted + 1, rejected)
            elif decoder.rejected_total == rejected + 1:
                assert decoder.accepted == accepted
            else:
                # Only a valid half sample may wait silently for its other half.
                assert (decoder.accepted, decoder.rejected_total) == (accepted, rejected)
                assert isinstance(msg, can.Message) and msg.arbitration_id in sample_ids
        assert MALFORMED not in decoder.rejected    # the catch-all is a safety net, not a path
