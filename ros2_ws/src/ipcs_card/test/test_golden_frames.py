"""Golden frames: bytes written by hand from ros2_ws/src/ipcs_card/docs/card_protocol.md, not by the encoder.

Each frame here is what the document's frame map says must be on the wire (little-endian, node 1 IDs unless
a test says otherwise), so a change in the encoder or the decoder that both sides would agree on is still caught.
The boundary tests sit one step either side of every documented limit: the extreme 24-bit counts, the gap
limits, the per-sample encoder steps and the symmetric DAC range on both axes.
"""

import can
import pytest

from ipcs_card import protocol


def frame(arbitration_id, hex_bytes):
    return can.Message(arbitration_id=arbitration_id, data=bytes.fromhex(hex_bytes), is_extended_id=False)


def sample_pair(counter, xy_hex, angles_hex, status=0x01, xy_id=0x181, angles_id=0x281):
    """The two TPDOs of one sample: 2 x i24 counts, then the u8 counter and the u8 status."""
    tail = f"{counter:02x}{status:02x}"
    return frame(xy_id, xy_hex + tail), frame(angles_id, angles_hex + tail)


def decode_pair(decoder, pair):
    first = decoder.decode(pair[0])
    assert first is None
    return decoder.decode(pair[1])


# -- PC -> card: the encoder's bytes match the document ------------------------------------------

def test_command_frame_bytes_are_i16_x_i16_y_sequence_and_flags_little_endian():
    encoder = protocol.PcEncoder()
    msg = encoder.command_frame(1000, -2)
    assert (msg.arbitration_id, msg.is_extended_id, msg.dlc) == (0x201, False, 6)
    assert bytes(msg.data) == bytes.fromhex("e803" "feff" "00" "01")
    second = encoder.command_frame(-32767, 32767, output_enable=False)
    assert bytes(second.data) == bytes.fromhex("0180" "ff7f" "01" "00")


def test_command_sequence_wraps_after_255():
    encoder = protocol.PcEncoder()
    for _ in range(255):
        encoder.command_frame(0, 0)
    assert bytes(encoder.command_frame(0, 0).data)[4] == 0xFF
    assert bytes(encoder.command_frame(0, 0).data)[4] == 0x00


def test_big_endian_command_frame_bytes():
    msg = protocol.PcEncoder(protocol.CardProtocolConfig(byte_order="big")).command_frame(1000, -2)
    assert bytes(msg.data) == bytes.fromhex("03e8" "fffe" "00" "01")


def test_nmt_and_sync_frame_bytes():
    encoder = protocol.PcEncoder()
    enable = encoder.nmt_frame(protocol.NmtCommand.ENABLE)
    assert (enable.arbitration_id, bytes(enable.data)) == (0x000, bytes.fromhex("0101"))
    assert bytes(encoder.nmt_frame(protocol.NmtCommand.RESET, node_id=0).data) == bytes.fromhex("8100")
    assert bytes(encoder.nmt_frame(protocol.NmtCommand.ESTOP).data) == bytes.fromhex("0301")
    sync = encoder.sync_frame()
    assert (sync.arbitration_id, sync.dlc) == (0x080, 0)


@pytest.mark.parametrize("dac_x, dac_y", [(-32768, 0), (0, -32768), (32768, 0), (0, 32768)])
def test_command_encoder_refuses_codes_beyond_the_symmetric_range_on_either_axis(dac_x, dac_y):
    with pytest.raises(protocol.CardProtocolError, match="dac_y" if dac_x == 0 else "dac_x"):
        protocol.PcEncoder().command_frame(dac_x, dac_y)


# -- card -> PC: the encoder's bytes match the document ------------------------------------------

def test_sample_frames_bytes_are_two_i24_counts_counter_and_status():
    xy, angles = protocol.CardEncoder().sample_frames(7, [0x123456, -1, 3600, -3600], status=0x11)
    assert (xy.arbitration_id, xy.dlc, angles.arbitration_id, angles.dlc) == (0x181, 8, 0x281, 8)
    assert bytes(xy.data) == bytes.fromhex("563412" "ffffff" "07" "11")
    assert bytes(angles.data) == bytes.fromhex("100e00" "f0f1ff" "07" "11")


def test_sample_counts_go_out_modulo_2_24_and_counter_modulo_256():
    xy, _ = protocol.CardEncoder().sample_frames(256 + 3, [2 ** 24 + 5, -(2 ** 23), 0, 0])
    assert bytes(xy.data) == bytes.fromhex("050000" "000080" "03" "00")


def test_two_byte_counts_give_six_byte_samples():
    encoder = protocol.CardEncoder(protocol.CardProtocolConfig(count_bytes=2))
    xy, _ = encoder.sample_frames(1, [-2, 0x1234, 0, 0], status=1)
    assert bytes(xy.data) == bytes.fromhex("feff" "3412" "01" "01")


def test_heartbeat_and_fault_frame_bytes():
    encoder = protocol.CardEncoder()
    heartbeat = encoder.heartbeat_frame(protocol.CardState.ENABLED)
    assert (heartbeat.arbitration_id, bytes(heartbeat.data)) == (0x701, bytes.fromhex("05"))
    fault = encoder.fault_frame(0x8250, register=1, counter=7, info=0x12345678)
    assert (fault.arbitration_id, bytes(fault.data)) == (0x081, bytes.fromhex("5082" "01" "07" "78563412"))


def test_for_node_follows_canopen_predefined_ids():
    c = protocol.CardProtocolConfig.for_node(5)
    assert (c.sample_xy_id, c.sample_angles_id, c.command_id, c.heartbeat_id, c.fault_id) == \
        (0x185, 0x285, 0x205, 0x705, 0x085)


# -- decoding hand-written frames ------------------------------------------------------------------

def test_pc_decodes_a_hand_written_sample():
    sample = decode_pair(protocol.PcDecoder(), sample_pair(7, "563412" "ffffff", "100e00" "f0f1ff", status=0x11))
    status = protocol.SampleStatus.ENABLED | protocol.SampleStatus.LIMIT_X
    assert sample == protocol.EncoderSample(7, 0x123456, -1, 3600, -3600, status)


@pytest.mark.parametrize("wire_hex, count", [
    ("ffff7f", 2 ** 23 - 1),        # the largest positive i24
    ("000080", -(2 ** 23)),         # the most negative i24: exactly half the modulus
    ("010080", -(2 ** 23) + 1),
    ("ffffff", -1),
])
def test_first_sample_reads_the_extreme_24_bit_counts_as_signed(wire_hex, count):
    sample = decode_pair(protocol.PcDecoder(), sample_pair(1, wire_hex + wire_hex, wire_hex + wire_hex))
    assert sample.counts == (count,) * 4


@pytest.mark.parametrize("wire_hex, count", [("ff7f", 2 ** 15 - 1), ("0080", -(2 ** 15))])
def test_first_sample_reads_the_extreme_16_bit_counts_as_signed(wire_hex, count):
    config = protocol.CardProtocolConfig(count_bytes=2)
    sample = decode_pair(protocol.PcDecoder(config), sample_pair(1, wire_hex * 2, wire_hex * 2))
    assert sample.counts == (count,) * 4


def test_big_endian_sample_decodes():
    config = protocol.CardProtocolConfig(byte_order="big")
    sample = decode_pair(protocol.PcDecoder(config), sample_pair(1, "123456" "ffffff", "000e10" "fff1f0"))
    assert sample.counts == (0x123456, -1, 3600, -3600)


def test_pc_decodes_hand_written_heartbeat_and_fault():
    decoder = protocol.PcDecoder()
    assert decoder.decode(frame(0x701, "06")) == protocol.Heartbeat(protocol.CardState.FAULT)
    assert decoder.decode(frame(0x081, "0573" "81" "2a" "efbeadde")) == \
        protocol.FaultReport(code=0x7305, register=0x81, counter=42, info=0xDEADBEEF)
    assert decoder.decode(frame(0x701, "08")) is None and decoder.rejected[protocol.BAD_VALUE] == 1


def test_card_decodes_hand_written_command_nmt_and_sync():
    decoder = protocol.CardDecoder()
    assert decoder.decode(frame(0x201, "e803" "feff" "09" "01")) == \
        protocol.DacCommand(1000, -2, 9, protocol.CommandFlags.OUTPUT_ENABLE)
    assert decoder.decode(frame(0x000, "0201")) == protocol.NmtRequest(protocol.NmtCommand.DISABLE, 1)
    assert decoder.decode(frame(0x080, "")) == protocol.SyncTick()
    assert decoder.accepted == 3


@pytest.mark.parametrize("payload, accepted", [
    ("0180" "0180", True),          # -32767 on both axes: the symmetric limit
    ("ff7f" "ff7f", True),          # +32767
    ("0080" "0000", False),         # -32768 on X
    ("0000" "0080", False),         # -32768 on Y
])
def test_card_refuses_dac_code_minus_32768_on_either_axis(payload, accepted):
    decoder = protocol.CardDecoder()
    result = decoder.decode(frame(0x201, payload + "0001"))
    assert (result is not None) is accepted
    assert decoder.rejected[protocol.BAD_VALUE] == (0 if accepted else 1)


def test_card_applies_a_lower_dac_code_limit_to_both_axes():
    decoder = protocol.CardDecoder(protocol.CardProtocolConfig(dac_code_limit=1000))
    assert decoder.decode(frame(0x201, "e803" "18fc" "00" "01")) == protocol.DacCommand(1000, -1000, 0,
                                                                              protocol.CommandFlags.OUTPUT_ENABLE)
    assert decoder.decode(frame(0x201, "0000" "17fc" "01" "01")) is None          # Y = -1001
    assert decoder.decode(frame(0x201, "e903" "0000" "02" "01")) is None          # X = +1001
    assert decoder.rejected[protocol.BAD_VALUE] == 2


def test_reserved_command_flag_bits_are_refused():
    decoder = protocol.CardDecoder()
    assert decoder.decode(frame(0x201, "0000" "0000" "00" "02")) is None
    assert decoder.rejected[protocol.BAD_VALUE] == 1


def test_wrong_dlc_is_refused_on_both_sides():
    card, pc = protocol.CardDecoder(), protocol.PcDecoder()
    assert card.decode(frame(0x201, "0000" "0000" "00")) is None and card.rejected[protocol.WRONG_DLC] == 1
    assert pc.decode(frame(0x181, "000000" "000000" "01")) is None and pc.rejected[protocol.WRONG_DLC] == 1


# -- the gap limits, exactly -------------------------------------------------------------------------

@pytest.mark.parametrize("max_gap", [10, 3])
def test_sample_gap_is_accepted_up_to_max_sample_gap_lost_and_refused_one_beyond(max_gap):
    config = protocol.CardProtocolConfig(max_sample_gap=max_gap)
    decoder = protocol.PcDecoder(config)
    decode_pair(decoder, sample_pair(0, "000000" * 2, "000000" * 2))
    at_limit = decode_pair(decoder, sample_pair(max_gap + 1, "000000" * 2, "000000" * 2))
    assert at_limit is not None and at_limit.gap == max_gap and decoder.lost_samples == max_gap
    beyond = 2 * max_gap + 3             # max_gap + 1 lost after the sample at max_gap + 1
    assert decode_pair(decoder, sample_pair(beyond, "000000" * 2, "000000" * 2)) is None
    assert decoder.rejected[protocol.COUNTER_JUMP] == 1 and decoder.lost_samples == max_gap


@pytest.mark.parametrize("max_gap", [10, 3])
def test_command_gap_is_accepted_up_to_max_sequence_gap_lost_and_refused_one_beyond(max_gap):
    decoder = protocol.CardDecoder(protocol.CardProtocolConfig(max_sequence_gap=max_gap))
    decoder.decode(frame(0x201, "0000" "0000" "00" "01"))
    at_limit = decoder.decode(frame(0x201, f"0000" "0000" f"{max_gap + 1:02x}" "01"))
    assert at_limit is not None and at_limit.gap == max_gap and decoder.lost_commands == max_gap
    beyond = 2 * max_gap + 3
    assert decoder.decode(frame(0x201, "0000" "0000" f"{beyond:02x}" "01")) is None
    assert decoder.rejected[protocol.COUNTER_JUMP] == 1 and decoder.lost_commands == max_gap


def test_a_counter_128_ahead_is_behind():
    """Counter differences are taken modulo 256: 1..127 ahead, -128..-1 behind (the document)."""
    decoder = protocol.PcDecoder(protocol.CardProtocolConfig(max_sample_gap=127))
    decode_pair(decoder, sample_pair(0, "000000" * 2, "000000" * 2))
    assert decode_pair(decoder, sample_pair(127, "000000" * 2, "000000" * 2)).gap == 126
    assert decode_pair(decoder, sample_pair(255, "000000" * 2, "000000" * 2)) is None     # 128 ahead
    assert decoder.rejected["stale"] == 1


# -- the encoder step limits, exactly ----------------------------------------------------------------

def le24(count):
    return (count % 2 ** 24).to_bytes(3, "little").hex()


@pytest.mark.parametrize("axis", range(4))
@pytest.mark.parametrize("sign", [1, -1])
def test_encoder_step_limit_is_inclusive_per_axis_and_sign(axis, sign):
    limit = 4000 if axis < 2 else 360
    for step, accepted in ((limit, True), (limit + 1, False)):
        decoder = protocol.PcDecoder()
        decode_pair(decoder, sample_pair(0, "000000" * 2, "000000" * 2))
        counts = [0, 0, 0, 0]
        counts[axis] = sign * step
        result = decode_pair(decoder, sample_pair(1, le24(counts[0]) + le24(counts[1]),
                                                  le24(counts[2]) + le24(counts[3])))
        assert (result is not None) is accepted, (step, sign)
        assert decoder.rejected[protocol.COUNT_JUMP] == (0 if accepted else 1)


def test_encoder_step_limit_scales_with_the_samples_elapsed():
    decoder = protocol.PcDecoder()
    decode_pair(decoder, sample_pair(0, "000000" * 2, "000000" * 2))
    ok = decode_pair(decoder, sample_pair(3, le24(12000) + le24(-12000), le24(1080) + le24(-1080)))
    assert ok is not None and ok.counts == (12000, -12000, 1080, -1080) and ok.gap == 2
    assert decode_pair(decoder, sample_pair(5, le24(12000 + 8001) + le24(-12000), le24(1080) + le24(-1080))) is None
    assert decoder.rejected[protocol.COUNT_JUMP] == 1


def test_counts_unwrap_across_the_24_bit_wrap():
    decoder = protocol.PcDecoder()
    decode_pair(decoder, sample_pair(0, "ffff7f" "000080", "000000" * 2))
    sample = decode_pair(decoder, sample_pair(1, "010080" "ffff7f", "000000" * 2))   # +2 and -1 across the wrap
    assert sample.counts[:2] == (2 ** 23 + 1, -(2 ** 23) - 1)


# -- configuration limits -----------------------------------------------------------------------------

@pytest.mark.parametrize("key, good, bad", [
    ("node_id", 127, 128),
    ("heartbeat_id", 0x7FF, 0x800),
    ("max_sample_gap", 127, 128),
    ("max_sequence_gap", 127, 128),
    ("max_cart_count_step", 2 ** 22, 2 ** 22 + 1),
    ("max_angle_count_step", 2 ** 22, 2 ** 22 + 1),
    ("dac_code_limit", 32767, 32768),
    ("count_bytes", 2, 4),
])
def test_config_limits_are_inclusive_and_the_next_value_is_refused(key, good, bad):
    assert getattr(protocol.CardProtocolConfig.from_mapping({key: good}), key) == good
    with pytest.raises(protocol.CardProtocolError, match=f"'{key}'"):
        protocol.CardProtocolConfig.from_mapping({key: bad})


@pytest.mark.parametrize("key", ["max_sample_gap", "max_sequence_gap", "node_id", "dac_code_limit"])
def test_config_lower_limits_are_one(key):
    assert getattr(protocol.CardProtocolConfig.from_mapping({key: 1}), key) == 1
    with pytest.raises(protocol.CardProtocolError, match=f"'{key}'"):
        protocol.CardProtocolConfig.from_mapping({key: 0})


def test_two_byte_counts_limit_the_step_to_2_14():
    assert protocol.CardProtocolConfig(count_bytes=2, max_cart_count_step=2 ** 14).max_cart_count_step == 2 ** 14
    with pytest.raises(protocol.CardProtocolError, match="'max_cart_count_step'"):
        protocol.CardProtocolConfig(count_bytes=2, max_cart_count_step=2 ** 14 + 1)


# -- one-line errors, exactly ---------------------------------------------------------------------------

@pytest.mark.parametrize("make, message", [
    (lambda: protocol.CardProtocolConfig.from_mapping([1]), "card protocol: expected a mapping, got list"),
    (lambda: protocol.CardProtocolConfig.from_mapping({"node": 1}),
     "card protocol key 'node': unknown key (expected one of node_id, nmt_id, sync_id, sample_xy_id, "
     "sample_angles_id, command_id, heartbeat_id, fault_id, byte_order, count_bytes, sample_rate_hz, "
     "heartbeat_period_s, max_sample_gap, max_sequence_gap, max_cart_count_step, max_angle_count_step, "
     "dac_code_limit)"),
    (lambda: protocol.CardProtocolConfig.from_mapping({"heartbeat_id": 0x181}),
     "card protocol key 'heartbeat_id': CAN ID 0x181 already used by 'sample_xy_id'"),
    (lambda: protocol.CardProtocolConfig(byte_order="middle"),
     "card protocol key 'byte_order': must be 'little' or 'big', got 'middle'"),
    (lambda: protocol.CardProtocolConfig(node_id="1"), "card protocol key 'node_id': expected an integer, got str '1'"),
    (lambda: protocol.CardProtocolConfig(max_sample_gap=0),
     "card protocol key 'max_sample_gap': must be in [1, 127], got 0"),
    (lambda: protocol.CardProtocolConfig(sample_rate_hz=0.0),
     "card protocol key 'sample_rate_hz': must be a finite number > 0, got 0.0"),
    (lambda: protocol.CardProtocolConfig(heartbeat_period_s=float("nan")),
     "card protocol key 'heartbeat_period_s': must be a finite number > 0, got nan"),
    (lambda: protocol.CardEncoder().sample_frames(0, [1, 2, 3]), "sample counts: expected 4 integers, got [1, 2, 3]"),
    (lambda: protocol.CardEncoder().sample_frames(0, [0, 0, 0, 0], status=0x40),
     "sample status: unknown bits in 0x40"),
    (lambda: protocol.CardEncoder().fault_frame(0x10000),
     "fault frame: code 65536, register 1 or info 0 out of range"),
    (lambda: protocol.PcEncoder().command_frame(0, 1.0),
     "command dac_y: expected an integer in [-32767, 32767], got 1.0"),
    (lambda: protocol.PcEncoder(protocol.CardProtocolConfig(sync_id=None)).sync_frame(),
     "sync frame: this card is configured without SYNC (sync_id: null)"),
])
def test_protocol_errors_are_exact(make, message):
    with pytest.raises(protocol.CardProtocolError) as info:
        make()
    assert str(info.value) == message


@pytest.mark.parametrize("bad", [True, 1.5, -1, 0x800])
def test_can_ids_must_be_11_bit_integers(bad):
    with pytest.raises(protocol.CardProtocolError, match="'fault_id'"):
        protocol.CardProtocolConfig(fault_id=bad)


def test_sync_can_be_switched_off_and_is_then_not_expected():
    config = protocol.CardProtocolConfig(sync_id=None)
    decoder = protocol.CardDecoder(config)
    assert decoder.decode(frame(0x080, "")) is None and decoder.rejected["unknown_id"] == 1


@pytest.mark.parametrize("code, register, info", [(0xFFFF, 0xFF, 0xFFFFFFFF), (0, 0, 0)])
def test_fault_frame_fields_at_their_limits(code, register, info):
    data = bytes(protocol.CardEncoder().fault_frame(code, register, 300, info).data)
    assert data == code.to_bytes(2, "little") + bytes([register, 300 & 0xFF]) + info.to_bytes(4, "little")


@pytest.mark.parametrize("register, info", [(0x100, 0), (-1, 0), (0, 2 ** 32), (0, -1)])
def test_fault_frame_fields_beyond_their_limits_are_refused(register, info):
    with pytest.raises(protocol.CardProtocolError, match="fault frame"):
        protocol.CardEncoder().fault_frame(0x1000, register, 0, info)
