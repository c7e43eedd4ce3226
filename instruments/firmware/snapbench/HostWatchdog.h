/*
 * HostWatchdog: stop the pump and vent the valve when the host goes quiet.
 *
 * The host arms it with the user-defined sysex 0x01 (F0 01 lsb msb F7: a timeout in ms, 14
 * bits, 0 disarms) and re-sends that message while idle; every byte from the host counts as a
 * sign of life (feed() from the sketch's loop). When armed and silent for longer than the
 * timeout, it stops every AccelStepper device (each sends its move-complete report with the
 * position reached), sets every PWM output to 0 (the Festo valve's setpoint: vented), says so
 * in a STRING_DATA message and disarms until the host arms it again.
 */
#ifndef HostWatchdog_h
#define HostWatchdog_h

#include <ConfigurableFirmata.h>
#include <FirmataFeature.h>
#include <AccelStepperFirmata.h>

#define SNAPBENCH_WATCHDOG 0x01

class HostWatchdog : public FirmataFeature
{
  public:
    explicit HostWatchdog(AccelStepperFirmata &steppers) : steppers(steppers) {}

    void feed() { lastHeard = millis(); }

    void handleCapability(byte pin) override {}
    boolean handlePinMode(byte pin, int mode) override { return false; }

    boolean handleSysex(byte command, byte argc, byte *argv) override
    {
      if (command != SNAPBENCH_WATCHDOG) {
        return false;
      }
      if (argc >= 2) {
        timeoutMs = (unsigned int)argv[0] | (unsigned int)argv[1] << 7;
        lastHeard = millis();
      }
      return true;
    }

    void reset() override { timeoutMs = 0; }

    void report(bool elapsed) override
    {
      if (timeoutMs == 0 || millis() - lastHeard <= timeoutMs) {
        return;
      }
      timeoutMs = 0;  // latched off until the host arms it again
      byte stop[2] = {ACCELSTEPPER_STOP, 0};
      for (byte dev = 0; dev < MAX_ACCELSTEPPERS; dev++) {
        stop[1] = dev;
        steppers.handleSysex(ACCELSTEPPER_DATA, 2, stop);  // unconfigured devices: ignored
      }
      for (byte pin = 0; pin < TOTAL_PINS; pin++) {
        if (Firmata.getPinMode(pin) == PIN_MODE_PWM && FIRMATA_IS_PIN_PWM(pin)) {
          analogWrite(PIN_TO_PWM(pin), 0);
          Firmata.setPinState(pin, 0);
        }
      }
      // a fixed text: sendStringf drops formats of 32 characters or more on an AVR
      Firmata.sendString(F("watchdog: host silent: steppers stopped, PWM 0"));
    }

  private:
    AccelStepperFirmata &steppers;
    unsigned int timeoutMs = 0;
    unsigned long lastHeard = 0;
};

#endif
