// firmata.js (npm `firmata`, what Johnny-Five uses) as a client of a Firmata board on a
// serial port, with its default options: it asks for the capabilities and waits for the
// answer before `ready`. Reads A0 and a key pin, writes PWM, moves an AccelStepper device and
// reads its position back; prints one JSON object and exits 0, or exits 2 on a time limit.
//   node firmata_client.js PORT
const Board = require("firmata");

const port = process.argv[2];
const out = {};
const limit = setTimeout(() => {
  console.log(JSON.stringify({ ...out, error: "time limit" }));
  process.exit(2);
}, 30000);
const board = new Board(port);
board.on("error", (e) => {
  console.log(JSON.stringify({ ...out, error: String(e) }));
  process.exit(2);
});
board.on("ready", () => {
  out.ready = true;
  out.firmware = board.firmware.name;
  out.version = [board.firmware.version.major, board.firmware.version.minor];
  out.pins = board.pins.length;
  out.analogPins = board.analogPins;
  board.analogRead(0, (value) => {
    if (out.a0 !== undefined) return;
    out.a0 = value;
    board.reportAnalogPin(0, 0);
    board.pinMode(5, board.MODES.INPUT);
    board.digitalRead(5, (level) => {
      if (out.key !== undefined) return;
      out.key = level;
      board.pinMode(9, board.MODES.PWM);
      board.analogWrite(9, 128);
      board.accelStepperConfig({
        deviceNum: 0, type: board.STEPPER.TYPE.DRIVER, stepSize: board.STEPPER.STEP_SIZE.HALF,
        stepPin: 2, directionPin: 3,
      });
      board.accelStepperSpeed(0, 200);
      board.accelStepperStep(0, 25, (position) => {
        out.moved_to = position;
        board.accelStepperReportPosition(0, (reported) => {
          out.reported = reported;
          clearTimeout(limit);
          console.log(JSON.stringify(out));
          process.exit(0);
        });
      });
    });
  });
});
