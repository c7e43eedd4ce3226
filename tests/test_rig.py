"""The real drivers (unmodified pyfirmata2 over a pty, the transducer driver over the simulated
DAQmx layer) against the simulated rig, in virtual time."""

from dataclasses import replace

import numpy as np
import pytest

from snapbench.instruments import firmata_codec as fc
from snapbench.instruments.base import InstrumentError
from snapbench.instruments.config import builtin_sim
from snapbench.instruments.rig import open_rig
from snapbench.mocks.physics import ActuatorModel, synthetic_curve
from snapbench.mocks.rig import Faults, Noise


def rig_with(**sim):
    return open_rig(builtin_sim(), sim_options=sim)


def prime(rig, fill_ul=2000.0):
    """S3.2 step 4: draw water from the reservoir, then close the circuit to the actuator."""
    rig.sim.set_stopcock("reservoir")
    rig.pump.draw(fill_ul, 90.0)
    rig.sim.set_stopcock("pump")
    rig.mark_volume_zero()


def test_board_identifies_itself_through_pyfirmata2():
    with rig_with() as rig:
        assert rig.link.firmware == "snapbench"
        assert rig.link.board.firmata_version == (2, 8)


def test_pump_moves_an_exact_number_of_steps():
    with rig_with() as rig:
        prime(rig)
        start = rig.pump.position
        move = rig.pump.dispense(100.0, 50.0)
        assert move.steps == 48  # 100 µL / 2.0833 µL per half-step
        assert rig.pump.position - start == 48
        assert rig.sim.arduino.state.steppers[0].position == rig.pump.position
        # the exact bytes the firmware received for that move
        sent = [m.data for m in rig.sim.arduino.log if m.kind == fc.START_SYSEX and m.channel == 0x62]
        assert tuple(fc.stepper_step(0, 48)) in sent
        assert tuple(fc.stepper_speed(0, 24.0)) in sent
        assert move.step_times().size == 48
        assert np.allclose(np.diff(move.step_times()), 1 / 24.0)


def test_negative_positions_round_trip_through_the_firmware():
    with rig_with() as rig:
        prime(rig, 3000.0)
        assert rig.pump.position == -1440  # drawn: sign-and-magnitude on the wire
        assert rig.sim.arduino.state.steppers[0].position == -1440
        assert rig.pump.fill_ul == pytest.approx(3000.0)


def test_travel_limits_refuse_to_run_past_the_syringe():
    with rig_with() as rig:
        with pytest.raises(InstrumentError, match="syringe would hold"):
            rig.pump.dispense(10.0, 50.0)  # empty syringe
        with pytest.raises(InstrumentError, match="syringe would hold"):
            rig.pump.draw(60_000.0, 90.0)  # 50 mL syringe
        with pytest.raises(ValueError, match="rate"):
            rig.pump.start(10.0, 500.0)


def test_valve_pwm_reaches_the_line():
    cfg = builtin_sim()
    with open_rig(replace(cfg, valve=replace(cfg.valve, output="pwm"))) as rig:
        rig.valve.set_kpa(30.0)
        rig.clock.sleep(0.5)
        assert rig.sim.line.setpoint == pytest.approx(30.0, abs=200 / 255)
        assert rig.sim.line_kpa() == pytest.approx(rig.sim.line.setpoint, abs=0.05)
        assert rig.sim.arduino.state.pwm[9] == pytest.approx(30 / 200, abs=1 / 255)
        with pytest.raises(ValueError, match="max_kpa"):
            rig.valve.set_kpa(61.0)
        rig.valve.vent()
        rig.clock.sleep(0.5)
        assert rig.sim.line_kpa() < 0.1


def settle(rig, seconds=0.05):
    """Let the key reports arrive and pass the debounce time."""
    rig.keys.poll()
    rig.clock.sleep(seconds)
    return rig.keys.poll()


def test_key_presses_arrive_as_debounced_events():
    acts = {"G4": ActuatorModel(synthetic_curve(10.0, 3.0)),
            "B4": ActuatorModel(synthetic_curve(20.0, 6.0))}
    with rig_with(line_actuators=acts) as rig:
        rig.valve.set_kpa(15.0)
        rig.clock.sleep(1.0)
        ev = settle(rig)
        assert [(e.note, e.kind) for e in ev] == [("G4", "press")]
        rig.valve.set_kpa(25.0)
        rig.clock.sleep(1.0)
        ev = settle(rig)
        assert [(e.note, e.kind) for e in ev] == [("B4", "press")]
        rig.valve.vent()
        ev = []
        for _ in range(100):  # watch the fall in 10 ms increments
            rig.clock.sleep(0.01)
            ev += rig.keys.poll()
        ev += settle(rig)
        assert sorted((e.note, e.kind) for e in ev) == [("B4", "release"), ("G4", "release")]
        t_b = next(e.t for e in ev if e.note == "B4")
        t_g = next(e.t for e in ev if e.note == "G4")
        assert t_b <= t_g  # B4 (higher p_min) retracts first on the way down


def test_debounce_rejects_contact_bounce():
    with rig_with() as rig:
        k = rig.keys
        c = rig.clock
        k._edge("D4", True)
        c.sleep(0.001)
        k._edge("D4", False)  # bounce
        c.sleep(0.001)
        k._edge("D4", True)
        c.sleep(0.02)
        ev = k.poll()
        assert [(e.note, e.kind) for e in ev] == [("D4", "press")]


def test_transducer_noise_statistics_as_configured():
    noise = Noise(white_kpa=0.2, mains_kpa=0.0, drift_kpa_per_h=0.0, offset_kpa=1.5, seed=3)
    with rig_with(noise=noise) as rig:
        r = rig.transducer.read_now(1.0)
        assert r.count == 10001
        assert r.mean_kpa == pytest.approx(1.5, abs=0.02)
        assert r.std_kpa == pytest.approx(0.2, rel=0.05)
        rig.transducer.zero()
        assert rig.transducer.read_now(1.0).mean_kpa == pytest.approx(0.0, abs=0.02)
        t, p = rig.transducer.samples(rig.clock.now() - 0.5, rig.clock.now())
        steps = np.unique(np.round(np.diff(np.unique(p)) / (50 * 20 / 65536)))
        assert steps.min() >= 1  # pressures fall on the 15.26 Pa grid of the 16-bit card


def test_mains_pickup_rejected_over_whole_periods():
    noise = Noise(white_kpa=0.0, mains_kpa=1.0, drift_kpa_per_h=0.0, offset_kpa=0.0, quantise=False)
    with rig_with(noise=noise) as rig:
        t0 = rig.clock.now() + 0.1
        good = rig.transducer.average(t0, t0 + 0.023)  # 23 ms: one step at 90 µL/s
        plain = rig.transducer.average(t0 + 0.05, t0 + 0.073, mains_reject=False)
        assert abs(good.mean_kpa) < 0.01
        assert abs(plain.mean_kpa) > 0.05


def test_stroke_records_every_step_and_sees_the_snap():
    with rig_with(noise=Noise(mains_kpa=0.2)) as rig:
        prime(rig)
        rig.transducer.zero()
        got = []
        up = rig.stroke(700.0, 50.0, got.append)
        assert len(up) == len(got) == 336
        p = np.array([s.p_kpa for s in up])
        snap = int(np.argmin(np.diff(p)))
        assert p[snap] - p[snap + 1] > 3.0  # the isochoric snap: a sudden drop at one step
        assert 500 < up[snap].volume_ul < 540  # at the ▶ volume, 520 µL
        assert 12.5 < p[: snap + 1].max() < 15.0  # p_max 13.29 kPa, Mullins-stiffened cycle 1


# --- faults --------------------------------------------------------------------------------


def assert_safe(rig):
    s = rig.sim.arduino.state.steppers.get(0)
    assert s is None or not s.moving
    assert rig.sim.line.setpoint == 0.0


def test_fault_serial_disconnect():
    with rig_with(faults=Faults(disconnect_at=30.0)) as rig:
        prime(rig)
        got = []
        with pytest.raises(InstrumentError) as e:
            rig.stroke(700.0, 50.0, got.append)
        assert e.value.instrument in ("pump", "arduino")
        assert "serial" in str(e.value) and "USB" in str(e.value)
        assert got and got[-1].t_s <= 34.0
        assert_safe(rig)


def test_fault_daq_timeout():
    with rig_with(faults=Faults(daq_timeout_at=28.0)) as rig:
        prime(rig)
        got = []
        with pytest.raises(InstrumentError) as e:
            rig.stroke(700.0, 50.0, got.append)
        assert e.value.instrument == "transducer" and "-200284" in str(e.value)
        assert len(got) > 50 and got[-1].t_s < 28.0
        assert_safe(rig)


def test_fault_sensor_saturation_keeps_earlier_samples():
    with rig_with(faults=Faults(saturate_at=27.0)) as rig:
        prime(rig)
        rig.transducer.record = []
        got = []
        with pytest.raises(InstrumentError) as e:
            rig.stroke(700.0, 50.0, got.append)
        assert e.value.instrument == "transducer" and "saturated" in str(e.value)
        raw_t = np.concatenate([t for t, _ in rig.transducer.record])
        assert raw_t.max() < 27.0 and raw_t.size > 1000
        assert got and got[-1].t_s < 27.0
        assert_safe(rig)


def test_fault_stuck_valve_detected():
    with rig_with(faults=Faults(valve_stuck_at=1.0)) as rig:
        rig.sim.set_stopcock("valve")
        rig.valve.set_kpa(20.0)
        rig.clock.sleep(2.0)
        with pytest.raises(InstrumentError) as e:
            rig.verify_vented()
        assert e.value.instrument == "valve" and "stuck" in str(e.value)
        assert rig.valve.setpoint_kpa == 0.0  # vent was commanded; the error tells the operator


def test_fault_leak_detected():
    with rig_with(faults=Faults(leak_ul_s_per_kpa=0.5)) as rig:
        prime(rig)
        rig.stroke(250.0, 50.0)
        with pytest.raises(InstrumentError) as e:
            rig.leak_test(hold_s=10.0)
        assert e.value.instrument == "circuit" and "leak" in str(e.value)
        assert_safe(rig)


def test_no_leak_passes():
    with rig_with(noise=Noise(mains_kpa=0.5, white_kpa=0.05, drift_kpa_per_h=0.0)) as rig:
        prime(rig)
        rig.stroke(250.0, 50.0)
        assert abs(rig.leak_test(hold_s=10.0)) < 0.3


def test_fault_actuator_burst():
    with rig_with(faults=Faults(burst_kpa=12.0)) as rig:
        prime(rig)
        rig.transducer.zero()
        got = []
        with pytest.raises(InstrumentError) as e:
            rig.stroke(700.0, 50.0, got.append)
        assert e.value.instrument == "actuator" and "burst" in str(e.value)
        assert max(s.p_kpa for s in got) > 11.0
        assert_safe(rig)


def test_overpressure_ceiling_stops_the_pump():
    with rig_with() as rig:
        prime(rig)
        with pytest.raises(InstrumentError, match="overpressure"):
            rig.stroke(1000.0, 50.0, p_ceiling_kpa=10.0)
        assert_safe(rig)


def test_bad_rig_config_errors_name_key_value_and_form(tmp_path):
    from snapbench.instruments.config import ConfigError, load

    f = tmp_path / "rig.toml"
    port = '[arduino]\nport = "/dev/ttyACM0"\n'
    f.write_text(port + '[pump]\nstep_pin = -1\n')
    with pytest.raises(ConfigError, match=r"pump.step_pin = -1: expected an integer pin number"):
        load(f)
    f.write_text(port + '[transducer]\nmains_hz = 55\n')
    with pytest.raises(ConfigError, match=r"transducer.mains_hz = 55: expected 50 or 60"):
        load(f)
    f.write_text(port + '[valve]\nbogus = 1\n')
    with pytest.raises(ConfigError, match=r"valve.bogus"):
        load(f)
    # a file that names no port is refused: the default would be a simulation
    for text in ("", '[pump]\nstep_pin = 2\n', '[arduino]\nbaud = 57600\n'):
        f.write_text(text)
        with pytest.raises(ConfigError, match=r"no \[arduino\] port"):
            load(f)
    f.write_text('not toml [')
    with pytest.raises(ConfigError, match="not valid TOML"):
        load(f)
    cfg = builtin_sim()
    assert cfg.pump.ul_per_step == pytest.approx(2.0833, abs=1e-4)
    assert replace(cfg.pump, microsteps=1).ul_per_step == pytest.approx(4.1667, abs=1e-4)


def test_valve_through_a_daq_analog_output():
    cfg = builtin_sim()
    cfg = replace(cfg, valve=replace(cfg.valve, output="daq"))
    with open_rig(cfg) as rig:
        rig.valve.set_kpa(40.0)
        rig.clock.sleep(0.5)
        assert rig.sim.line.setpoint == pytest.approx(40.0, abs=1e-9)
        rig.valve.vent()
        assert rig.sim.line.setpoint == 0.0


@pytest.mark.parametrize("output", ["pwm", "daq"])
def test_the_valve_ceiling_holds_on_every_output_path(output):
    """valve.max_kpa (60 kPa) is the rig's safety: a setpoint above it is refused on the PWM
    path and on the DAQ's analog output, and so is a hardware-timed waveform that goes above
    it anywhere; the line never sees the excess."""
    cfg = builtin_sim()
    cfg = replace(cfg, valve=replace(cfg.valve, output=output))
    with open_rig(cfg) as rig:
        rig.valve.set_kpa(30.0)
        rig.clock.sleep(0.5)
        for bad in (60.01, 61.0, 199.0, float("nan")):
            with pytest.raises(ValueError, match="max_kpa"):
                rig.valve.set_kpa(bad)
        assert rig.valve.setpoint_kpa == 30.0
        rig.clock.sleep(0.5)
        assert rig.sim.line_kpa() == pytest.approx(30.0, abs=200 / 255)
        if output == "daq":
            with pytest.raises(ValueError, match="max_kpa"):
                rig.valve.play([0.0, 30.0, 60.5, 0.0], 100.0, 3)
            rig.clock.sleep(1.0)
            assert rig.sim.line_kpa() == pytest.approx(30.0, abs=0.05)  # nothing was played
            rig.valve.play([0.0, 30.0, 60.0, 0.0], 100.0, 1)  # at the ceiling itself: fine
        else:
            with pytest.raises(InstrumentError, match="DAQ analog output"):
                rig.valve.play([0.0, 30.0], 100.0, 1)
        rig.valve.vent()


def test_slew_limited_valve_ramps_in_clock_time():
    cfg = builtin_sim()
    cfg = replace(cfg, valve=replace(cfg.valve, slew_kpa_s=20.0))
    with open_rig(cfg) as rig:
        t0 = rig.clock.now()
        rig.valve.set_kpa(30.0)
        assert rig.clock.now() - t0 == pytest.approx(1.5, abs=0.02)


def test_missing_move_complete_times_out_safely():
    with rig_with() as rig:
        prime(rig)
        rig.sim.arduino._complete = lambda *a: None  # the report never comes
        with pytest.raises(InstrumentError, match="no move-complete report"):
            rig.stroke(50.0, 50.0)
        assert not rig.pump.moving


def test_analog_reporting_at_the_sampling_interval():
    with rig_with() as rig:
        seen = []
        pin = rig.link.board.get_pin("a:0:i")
        pin.register_callback(seen.append)
        for _ in range(20):
            rig.clock.sleep(rig.link.sampling_s)
        rig.link.sync()
        assert len(seen) >= 10 and all(v == 0.0 for v in seen)  # A0: the vented valve


def test_rig_check_reports_a_bad_daq_channel():
    from snapbench.instruments.rig import check

    cfg = builtin_sim()
    rows = check(replace(cfg, transducer=replace(cfg.transducer, channel="cDAQ9Mod9/ai7")))
    bad = [r for r in rows if not r[1]]
    assert bad and bad[0][0] == "transducer" and "channel" in bad[0][2]


@pytest.mark.parametrize("step_s,periods", [(0.0231, 1), (0.0417, 2), (0.0199, 1), (0.13, 6)])
def test_mains_window_is_whole_periods_within_the_step(step_s, periods):
    """The averaging window: as many whole 20 ms periods as fit in the step (at least one),
    centred on it; at 90 µL/s a 23 ms step is averaged over 20 ms, not 40."""
    with rig_with() as rig:
        a, b = rig.transducer.window(10.0, 10.0 + step_s)
        assert b - a == pytest.approx(periods * 0.02, abs=1e-12)
        assert (a + b) / 2 == pytest.approx(10.0 + step_s / 2)
        if step_s >= 0.02:
            assert b - a <= step_s + 1e-12  # never longer than the step it stands for


def test_a_default_run_carries_the_mains_pickup_of_the_paper_rig():
    """The simulated transducer has the paper's main noise source, 50 Hz pickup (0.5 kPa
    here), on top of 0.05 kPa of white noise: the spread of the samples within a step is the
    RMS of both, sqrt(0.5^2 / 2 + 0.05^2) = 0.357 kPa, whatever the step's mean; without the
    pickup it would be 0.05."""
    with rig_with() as rig:
        prime(rig)
        samples = rig.stroke(200.0, 50.0)
    spread = np.median([s.p_std_kpa for s in samples])
    assert spread == pytest.approx(np.sqrt(0.5**2 / 2 + 0.05**2), rel=0.1)


def test_a_tripped_watchdog_stops_the_run_with_its_own_reason():
    """The board's note that its watchdog stopped the pump and turned its PWM off (this
    computer went quiet too long): the next step of a stroke fails with that reason, not as
    a lost link, and the rig reads as safe with the pump stopped."""
    from snapbench.mocks import firmware as fw

    with rig_with() as rig:
        prime(rig)
        note = fw.string_data(fw.WATCHDOG_NOTE)
        rig.link._on_string(*note[2:-1])  # as pyfirmata2 hands a STRING_DATA body over
        with pytest.raises(InstrumentError) as e:
            rig.stroke(100.0, 50.0)
        assert "host-loss watchdog stopped the pump and turned its PWM outputs off" in str(e.value)
        assert "serial link" not in str(e.value)
        assert rig.safe()["pump"] == "stopped"
