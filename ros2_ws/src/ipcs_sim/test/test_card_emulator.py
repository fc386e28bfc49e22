"""The stand-in card (ipcs_sim.card_emulator) against the protocol's PC side and the plant."""

import math

import can
import pytest

from ipcs_card import protocol
from ipcs_model.actuator import force_to_code
from ipcs_model.params import load_rig_params
from ipcs_sim.card_emulator import CardEmulator, OutputChange
from ipcs_sim.plant import RigPlant

PARAMS = load_rig_params()
CONFIG = protocol.CardProtocolConfig(sync_id=None)
STOP = math.radians(PARAMS.pendulum.stop_angle_deg)


class RecordingPlant:
    """Counts that change every step, the inputs it was given, a settable true state."""

    def __init__(self):
        self.inputs = []
        self.state = [0.0] * 8
        self.counts = (10, -20, 30, -40)

    def step(self, codes):
        self.inputs.append(tuple(codes))
        self.counts = tuple(c + 1 for c in self.counts)
        return self.counts


def decode_all(frames, decoder=None):
    decoder = decoder or protocol.PcDecoder(CONFIG)
    return [d for d in (decoder.decode(f) for f in frames) if d is not None]


def tick(card):
    frames = card.begin_sample()
    card.finish_sample()
    return frames


def enable(card, pc):
    _, replies = card.receive(pc.nmt_frame(protocol.NmtCommand.ENABLE))
    return replies


def test_sample_frames_carry_the_plants_counts_counter_and_status():
    plant = RecordingPlant()
    card = CardEmulator(plant, CONFIG)
    decoder = protocol.PcDecoder(CONFIG)
    seen = []
    for _ in range(300):        # across the u8 counter's wrap
        counts_before = plant.counts
        samples = [d for d in decode_all(tick(card), decoder) if isinstance(d, protocol.EncoderSample)]
        assert len(samples) == 1
        assert samples[0].counts == counts_before
        seen.append(samples[0])
    assert [s.counter for s in seen[:3]] == [0, 1, 2] and seen[256].counter == 0
    assert decoder.rejected_total == 0 and decoder.lost_samples == 0
    assert all(s.status == protocol.SampleStatus(0) for s in seen), "DISABLED: no status bit"


def test_heartbeat_every_period_and_at_once_on_every_state_change():
    card = CardEmulator(RecordingPlant(), CONFIG)
    pc = protocol.PcEncoder(CONFIG)
    beats = []
    for k in range(101):
        beats += [(k, d.state) for d in decode_all(tick(card)) if isinstance(d, protocol.Heartbeat)]
    every = round(CONFIG.heartbeat_period_s * CONFIG.sample_rate_hz)
    assert beats == [(k, protocol.CardState.DISABLED) for k in (0, every, 2 * every)]
    assert [d.state for d in decode_all(enable(card, pc))] == [protocol.CardState.ENABLED]
    assert decode_all(enable(card, pc)) == [], "no change, no extra heartbeat"
    _, replies = card.receive(pc.nmt_frame(protocol.NmtCommand.DISABLE))
    assert [d.state for d in decode_all(replies)] == [protocol.CardState.DISABLED]


def test_output_is_zero_unless_enabled_and_output_enable_and_acts_from_the_next_tick():
    plant = RecordingPlant()
    card = CardEmulator(plant, CONFIG, watchdog_samples=None)
    pc = protocol.PcEncoder(CONFIG)
    tick(card)
    card.receive(pc.command_frame(1000, -2000))          # DISABLED: ignored for the output
    tick(card)
    enable(card, pc)
    tick(card)                                            # enabled, but the old command is forgotten
    card.receive(pc.command_frame(1500, -2500, output_enable=False))
    tick(card)
    card.receive(pc.command_frame(1500, -2500))
    assert plant.inputs == [(0, 0)] * 4, "nothing acts before the tick after the frame"
    tick(card)
    tick(card)
    assert plant.inputs[4:] == [(1500, -2500)] * 2
    assert card.output_changes == [OutputChange(4, (1500, -2500), 2)]
    card.receive(pc.nmt_frame(protocol.NmtCommand.DISABLE))
    tick(card)
    assert plant.inputs[-1] == (0, 0) and card.output_changes[-1] == OutputChange(6, (0, 0), None)
    assert card.commands_applied == 3


def test_status_bits_follow_the_card_state():
    card = CardEmulator(RecordingPlant(), CONFIG, watchdog_samples=None)
    pc = protocol.PcEncoder(CONFIG)
    enable(card, pc)
    status = [d for d in decode_all(tick(card)) if isinstance(d, protocol.EncoderSample)][0].status
    assert status == protocol.SampleStatus.ENABLED
    card.receive(pc.nmt_frame(protocol.NmtCommand.ESTOP))
    status = [d for d in decode_all(tick(card)) if isinstance(d, protocol.EncoderSample)][0].status
    assert status == protocol.SampleStatus.ESTOP


def test_command_watchdog_latches_fault_with_zero_output_until_reset():
    plant = RecordingPlant()
    card = CardEmulator(plant, CONFIG, watchdog_samples=5)
    pc = protocol.PcEncoder(CONFIG)
    enable(card, pc)
    for _ in range(10):                                   # fed every sample: no trip
        card.receive(pc.command_frame(300, 400))
        tick(card)
    assert card.state is protocol.CardState.ENABLED
    decoded = []
    for _ in range(6):
        decoded += decode_all(tick(card))
    faults = [d for d in decoded if isinstance(d, protocol.FaultReport)]
    assert len(faults) == 1 and faults[0].code == protocol.FaultCode.COMMAND_TIMEOUT
    assert card.state is protocol.CardState.FAULT and card.watchdog_trips == 1
    # Five ticks without a command: the fifth one already outputs 0 V.
    assert plant.inputs[-6:] == [(300, 400)] * 4 + [(0, 0)] * 2
    assert any(isinstance(d, protocol.Heartbeat) and d.state is protocol.CardState.FAULT for d in decoded)
    last_status = [d for d in decoded if isinstance(d, protocol.EncoderSample)][-1].status
    assert last_status == protocol.SampleStatus.FAULT | protocol.SampleStatus.WATCHDOG
    enable(card, pc)
    assert card.state is protocol.CardState.FAULT, "ENABLE does not clear a latched fault"
    card.receive(pc.nmt_frame(protocol.NmtCommand.RESET))
    assert card.state is protocol.CardState.DISABLED
    enable(card, pc)
    card.receive(pc.command_frame(10, 20))
    tick(card)
    assert plant.inputs[-1] == (10, 20)


def test_estop_latches_until_reset_and_reset_never_enables():
    plant = RecordingPlant()
    card = CardEmulator(plant, CONFIG, watchdog_samples=None)
    pc = protocol.PcEncoder(CONFIG)
    enable(card, pc)
    card.receive(pc.command_frame(900, 900))
    tick(card)
    card.receive(pc.nmt_frame(protocol.NmtCommand.ESTOP))
    enable(card, pc)
    card.receive(pc.command_frame(901, 901))
    tick(card)
    assert card.state is protocol.CardState.ESTOP and plant.inputs == [(900, 900), (0, 0)]
    card.receive(pc.nmt_frame(protocol.NmtCommand.RESET))
    assert card.state is protocol.CardState.DISABLED


def test_limit_switch_faults_an_enabled_card():
    plant = RecordingPlant()
    card = CardEmulator(plant, CONFIG, watchdog_samples=None, limit_switch_m=0.155)
    pc = protocol.PcEncoder(CONFIG)
    enable(card, pc)
    card.receive(pc.command_frame(100, 0))
    tick(card)
    plant.state = [0.0, -0.156] + [0.0] * 6
    decoded = decode_all(tick(card))
    assert [d.code for d in decoded if isinstance(d, protocol.FaultReport)] == [protocol.FaultCode.LIMIT_SWITCH]
    status = [d for d in decoded if isinstance(d, protocol.EncoderSample)][0].status
    assert status == protocol.SampleStatus.FAULT | protocol.SampleStatus.LIMIT_Y
    assert plant.inputs[-1] == (0, 0) and card.limit_trips == 1


def test_lockstep_answer_is_the_command_numbered_with_the_sample_counter():
    card = CardEmulator(RecordingPlant(), CONFIG, watchdog_samples=None)
    pc = protocol.PcEncoder(CONFIG)
    enable(card, pc)
    for k in range(300):
        card.begin_sample()
        card.finish_sample()
        assert not card.answered()
        pc.next_seq = (k - 1) & 0xFF                     # the answer to the previous sample: not this one
        card.receive(pc.command_frame(0, 0))
        assert not card.answered()
        pc.next_seq = k & 0xFF
        card.receive(pc.command_frame(0, 0))
        assert card.answered()


def test_rejected_frames_are_counted_and_change_nothing():
    plant = RecordingPlant()
    card = CardEmulator(plant, CONFIG, watchdog_samples=None)
    junk = [can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False),
            can.Message(arbitration_id=CONFIG.nmt_id, data=b"\x01", is_extended_id=False),
            can.Message(arbitration_id=CONFIG.nmt_id, data=b"\x01\x07", is_extended_id=False),
            can.Message(arbitration_id=CONFIG.command_id, data=b"\x00\x80\x00\x00\x01\x01", is_extended_id=False)]
    for frame in junk:
        decoded, replies = card.receive(frame)
        assert decoded is None and replies == []
    assert dict(card.decoder.rejected) == {"unknown_id": 1, "wrong_dlc": 1, "wrong_node": 1, "bad_value": 1}
    assert card.state is protocol.CardState.DISABLED and card.commands_applied == 0


def test_hold_until_enabled_keeps_the_plant_at_its_initial_state():
    plant = RecordingPlant()
    card = CardEmulator(plant, CONFIG, watchdog_samples=None, hold_until_enabled=True)
    for _ in range(5):
        tick(card)
    assert plant.inputs == [] and card.index == 5
    enable(card, protocol.PcEncoder(CONFIG))
    tick(card)
    assert plant.inputs == [(0, 0)]


def test_with_the_real_plant_two_cards_fed_alike_send_identical_frames():
    code = force_to_code(PARAMS, "x", 1.5)

    def run():
        plant = RigPlant(PARAMS, seed=3, encoder_noise_counts=0.7)
        plant.reset([0.0, 0.0, STOP, 0.0, 0.0, 0.0, 0.0, 0.0])
        card = CardEmulator(plant, CONFIG, watchdog_samples=None)
        pc = protocol.PcEncoder(CONFIG)
        enable(card, pc)
        frames = []
        for k in range(400):
            frames += [(f.arbitration_id, bytes(f.data)) for f in card.begin_sample()]
            card.finish_sample()
            card.receive(pc.command_frame(code if 50 <= k < 250 else 0, 0))
        return frames, plant.state

    first, state = run()
    second, state_again = run()
    assert first == second and list(state) == list(state_again)
    assert state[0] > 0.01, "1.5 N above the friction moved the cart"


def test_bad_construction_arguments_are_refused():
    with pytest.raises(ValueError, match="watchdog_samples"):
        CardEmulator(RecordingPlant(), CONFIG, watchdog_samples=0)
    with pytest.raises(ValueError, match="limit_switch_m"):
        CardEmulator(RecordingPlant(), CONFIG, limit_switch_m=-1.0)


def test_command_flags_and_decoded_types_are_what_the_pc_sends():
    card = CardEmulator(RecordingPlant(), CONFIG)
    decoded, _ = card.receive(protocol.PcEncoder(CONFIG).command_frame(5, 6))
    assert isinstance(decoded, protocol.DacCommand) and decoded.flags == protocol.CommandFlags.OUTPUT_ENABLE
