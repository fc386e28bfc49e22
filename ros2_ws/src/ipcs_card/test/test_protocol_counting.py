"""The card protocol's bookkeeping: every refusal counted each time under its reason, the sample status
handed out as read from the wire, and the fault frame's default fields. Frames are written by hand from
ros2_ws/src/ipcs_card/docs/card_protocol.md."""

import can
import pytest

from ipcs_card.protocol import (
    MALFORMED,
    UNKNOWN_ID,
    WRONG_DLC,
    CardDecoder,
    CardEncoder,
    CardProtocolConfig,
    CardProtocolError,
    PcDecoder,
    SampleStatus,
)


def frame(arbitration_id, hex_bytes):
    return can.Message(arbitration_id=arbitration_id, data=bytes.fromhex(hex_bytes), is_extended_id=False)


def test_every_refusal_is_counted_each_time_under_its_reason():
    pc = PcDecoder()
    for _ in range(3):
        assert pc.decode(frame(0x333, "00")) is None                  # no such ID: screened out
    for _ in range(2):
        assert pc.decode(frame(0x701, "0505")) is None                # heartbeat with DLC 2
    assert pc.rejected[UNKNOWN_ID] == 3 and pc.rejected[WRONG_DLC] == 2 and pc.rejected_total == 5
    card = CardDecoder()
    for _ in range(2):
        assert card.decode(frame(0x201, "0000" "0000" "00" "80")) is None   # reserved flag bit
    assert card.rejected_total == 2


def test_a_frame_that_fails_inside_decoding_is_counted_as_malformed_each_time():
    pc = PcDecoder()
    for _ in range(2):
        broken = frame(0x701, "05")
        broken.data = [300]          # passes the DLC screen, cannot become bytes
        assert pc.decode(broken) is None
    assert pc.rejected[MALFORMED] == 2 and pc.accepted == 0
    assert pc.decode(frame(0x701, "05")) is not None and pc.accepted == 1     # and decoding goes on


@pytest.mark.parametrize("status_hex, status", [("11", SampleStatus.ENABLED | SampleStatus.LIMIT_X),
                                                ("24", SampleStatus.FAULT | SampleStatus.LIMIT_Y)])
def test_samples_carry_the_status_byte_as_read(status_hex, status):
    pc = PcDecoder()
    for counter in ("00", "01"):          # the first sample and the one after it
        pc.decode(frame(0x181, "000000" "000000" + counter + status_hex))
        sample = pc.decode(frame(0x281, "000000" "000000" + counter + status_hex))
        assert isinstance(sample.status, SampleStatus) and sample.status == status


def test_a_fault_frame_with_only_a_code_has_register_one_counter_zero_and_no_info():
    fault = CardEncoder().fault_frame(0x7305)
    assert (fault.arbitration_id, bytes(fault.data)) == (0x081, bytes.fromhex("0573" "01" "00" "00000000"))


@pytest.mark.parametrize("key", ["max_cart_count_step", "max_angle_count_step"])
def test_encoder_step_limits_may_be_one_and_not_zero(key):
    assert getattr(CardProtocolConfig(**{key: 1}), key) == 1
    with pytest.raises(CardProtocolError, match=rf"^card protocol key '{key}': must be in \[1, "):
        CardProtocolConfig(**{key: 0})
