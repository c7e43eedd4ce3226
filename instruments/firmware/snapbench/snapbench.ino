/*
 * snapbench firmware for the bench's Arduino Uno: ConfigurableFirmata 3.4 with exactly the
 * features the snapbench host uses, at 57600 baud, plus a host-loss watchdog.
 *
 *   DigitalInput   the piano-key contacts (digital reports)
 *   DigitalOutput  the motorised stopcock, if any
 *   AnalogInput    the valve's actual-pressure output on A0 (the vent check)
 *   AnalogOutput   the valve's setpoint as PWM on pin 9
 *   AccelStepper   the syringe pump's stepper driver (step 2, dir 3)
 *   Reporting      the sampling interval
 *   HostWatchdog   no message from the host for the armed time: pump stopped, PWM 0
 *
 * Build with plain avr-gcc: instruments/firmware/build.sh (docs/instruments.md). In the
 * Arduino IDE: install ConfigurableFirmata from the library manager and open this folder.
 */

#include <ConfigurableFirmata.h>

#include <DigitalInputFirmata.h>
DigitalInputFirmata digitalInput;

#include <DigitalOutputFirmata.h>
DigitalOutputFirmata digitalOutput;

#include <AnalogInputFirmata.h>
AnalogInputFirmata analogInput;

#include <AnalogOutputFirmata.h>
AnalogOutputFirmata analogOutput;

#include <FirmataExt.h>
FirmataExt firmataExt;

#include <FirmataReporting.h>
FirmataReporting reporting;

#include <AccelStepperFirmata.h>
AccelStepperFirmata accelStepper;

#include "HostWatchdog.h"
HostWatchdog watchdog(accelStepper);

#define SNAPBENCH_BAUD 57600

void systemResetCallback()
{
  for (byte i = 0; i < TOTAL_PINS; i++) {
    if (FIRMATA_IS_PIN_ANALOG(i)) {
      Firmata.setPinMode(i, PIN_MODE_ANALOG);
    } else if (IS_PIN_DIGITAL(i)) {
      Firmata.setPinMode(i, PIN_MODE_OUTPUT);
    }
  }
  firmataExt.reset();
}

void setup()
{
  // the name and version first: some clients expect a reset to send them
  Firmata.setFirmwareNameAndVersion("snapbench", FIRMATA_FIRMWARE_MAJOR_VERSION,
                                    FIRMATA_FIRMWARE_MINOR_VERSION);
  // the version blink on pin 13 would hold the greeting back by about 3 s
  Firmata.disableBlinkVersion();
  Firmata.begin(SNAPBENCH_BAUD);
  Firmata.sendString(F("Booting device. Stand by..."));

  firmataExt.addFeature(digitalInput);
  firmataExt.addFeature(digitalOutput);
  firmataExt.addFeature(analogInput);
  firmataExt.addFeature(analogOutput);
  firmataExt.addFeature(reporting);
  firmataExt.addFeature(accelStepper);
  firmataExt.addFeature(watchdog);

  Firmata.attach(SYSTEM_RESET, systemResetCallback);
  Firmata.parse(SYSTEM_RESET);
}

void loop()
{
  while (Firmata.available()) {
    watchdog.feed();
    Firmata.processInput();
    if (!Firmata.isParsingMessage()) {
      break;
    }
  }
  firmataExt.report(reporting.elapsed());
}
