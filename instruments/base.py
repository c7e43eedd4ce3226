"""Shared driver pieces: the instrument error and the Firmata link over pyfirmata2."""

from __future__ import annotations

import contextlib
import select
import threading
import time
from typing import Callable

from ..errors import one_line
from . import firmata_codec as fc


class InstrumentError(RuntimeError):
    """A hardware problem, naming the instrument, what happened and what to check."""

    def __init__(self, instrument: str, what: str, check: str) -> None:
        self.instrument = instrument
        self.what = what
        self.check = check
        super().__init__(f"{instrument}: {what}; check {check}")


_BOARD = None


def _hung_up(sp) -> bool:
    """True once the port reports a hangup (a pulled USB cable, a closed pty).

    Asked of the port itself, now: the reader thread notices only at its next read, which
    can come many samples later, and each of those would be recorded as if the board were
    still there. Ports without a file descriptor (Windows, test doubles) answer False.
    """
    try:
        fd = sp.fileno()
    except Exception:
        return False
    if not isinstance(fd, int) or fd < 0 or not hasattr(select, "poll"):
        return False
    poller = select.poll()
    poller.register(fd, select.POLLHUP | select.POLLERR | select.POLLNVAL)
    try:
        return any(ev & (select.POLLHUP | select.POLLERR | select.POLLNVAL)
                   for _, ev in poller.poll(0))
    except OSError:
        return True


def _board_class():
    """pyfirmata2's Arduino, hardened where bytes from the board are untrusted.

    pyfirmata2 hands each frame to its handler; a frame shorter than the handler expects (a
    cut firmware report, say) raises out of its reader thread and ends it, and the link with it.
    Here such a frame is counted in ``bad_frames`` and dropped, as the firmware drops a frame
    it cannot parse. ``__del__`` of a board whose constructor was interrupted (Ctrl-C during
    the reset wait) would raise on the missing attributes; it is quiet here.
    """
    global _BOARD
    if _BOARD is None:
        import pyfirmata2

        class Board(pyfirmata2.Arduino):
            bad_frames = 0

            def iterate(self):
                try:
                    super().iterate()
                except (TypeError, IndexError, KeyError, UnicodeDecodeError, ValueError):
                    self.bad_frames += 1

            def __del__(self):
                with contextlib.suppress(Exception):
                    super().__del__()

        _BOARD = Board
    return _BOARD


class FirmataLink:
    """One Arduino running ConfigurableFirmata, opened with the unmodified pyfirmata2.

    Opening it resets the board's Firmata state (SYSTEM_RESET: every stepper freed, every pin
    back to a low output, as an Uno that the port's DTR line resets starts), reads the
    greeting and, on snapbench's own firmware, arms its host-loss watchdog and keeps it fed
    from a thread. pyfirmata2's sysex handler table is shared by every Board of the process, so
    one link owns the AccelStepper handler and dispatches replies to the registered listeners.
    """

    def __init__(self, port: str, *, baud: int = 57600, setup_wait_s: float = 5.0,
                 sampling_ms: int = 20, watchdog_s: float = 0.0) -> None:
        """``watchdog_s``: how long the board may hear nothing from this computer before it
        stops the pump and vents the valve (0: not armed; only snapbench's firmware has it)."""
        import pyfirmata2
        import serial

        self._serial_errors = (serial.SerialException, OSError, AttributeError, TypeError)
        # pyfirmata2 waits this long after opening for the Arduino's auto-reset
        pyfirmata2.pyfirmata2.BOARD_SETUP_WAIT_TIME = setup_wait_s
        self.port = port
        try:
            self.board = _board_class()(port, baudrate=baud)
        except (*self._serial_errors, ValueError, IndexError) as e:
            raise InstrumentError(
                "arduino", f"cannot open {port}: {one_line(str(e))}",
                "the USB cable, the port name in the rig config and that no other program "
                "holds the port") from None
        self.closed = False
        self._stepper_listeners: list[Callable[[list[int]], None]] = []
        self._lock = threading.Lock()
        self._pong = threading.Condition()
        self._pongs = 0
        self.messages: list[str] = []  # the board's STRING_DATA notes, in order
        self.tripped: str | None = None  # the watchdog's note, once it has stopped the rig
        self.watchdog_s = 0.0
        self._last_write = time.monotonic()
        self._stop = threading.Event()
        self.board.add_cmd_handler(fc.ACCELSTEPPER, self._on_stepper)
        self.board.add_cmd_handler(fc.REPORT_VERSION, self._on_version)
        self.board.add_cmd_handler(fc.STRING_DATA, self._on_string)
        self.board.samplingOn(sampling_ms)
        self.sampling_s = sampling_ms / 1000.0  # the board reports analog inputs this often
        try:
            self.write("arduino", lambda: self.board.sp.write(bytes([fc.SYSTEM_RESET])))
            self.identify()
            if watchdog_s > 0 and self.has_watchdog:
                self._arm(watchdog_s)
        except BaseException:
            self.close()
            raise

    @property
    def firmware(self) -> str | None:
        return self.board.firmware

    @property
    def has_watchdog(self) -> bool:
        """The board runs snapbench's firmware (instruments/firmware), which has the host-loss
        watchdog; stock ConfigurableFirmata has not."""
        return self.board.firmware == fc.FIRMWARE_NAME

    def _on_stepper(self, *data: int) -> None:
        for fn in list(self._stepper_listeners):
            fn(list(data))

    def _on_version(self, major: int, minor: int) -> None:
        self.board.firmata_version = (major, minor)
        with self._pong:
            self._pongs += 1
            self._pong.notify_all()

    def _on_string(self, *data: int) -> None:
        text = fc.decode_string(data)
        self.messages.append(text)
        if text.startswith(fc.WATCHDOG_NOTE):
            self.tripped = text

    def _arm(self, timeout_s: float) -> None:
        body = fc.watchdog_arm(timeout_s)
        self.watchdog_s = timeout_s
        self.write("arduino", lambda: self.board.send_sysex(fc.WATCHDOG, body))
        # a write every quarter of the timeout keeps it fed while the rig idles (a long stroke
        # is one message at its start); the thread runs on the wall clock, as the board's does
        threading.Thread(target=self._keepalive, args=(body, timeout_s / 4), daemon=True,
                         name="firmata-keepalive").start()

    def _keepalive(self, body: list[int], period_s: float) -> None:
        while not self._stop.wait(period_s / 2):
            if time.monotonic() - self._last_write < period_s:
                continue
            try:
                self.write("arduino", lambda: self.board.send_sysex(fc.WATCHDOG, body))
            except InstrumentError:
                return  # lost, tripped or closed: nothing left to keep alive

    def sync(self, timeout_s: float = 1.0) -> None:
        """Barrier: return once everything the board sent before now has been handled.

        Asks for the protocol version and waits for the reply, which the board sends after
        anything it sent earlier and pyfirmata2 handles in order.
        """
        with self._pong:
            want = self._pongs + 1
        self.write("arduino", lambda: self.board.sp.write(bytes([fc.REPORT_VERSION])))
        with self._pong:
            if not self._pong.wait_for(lambda: self._pongs >= want, timeout_s):
                raise InstrumentError("arduino", f"no reply to a version query in {timeout_s:g} s",
                                      "the USB cable and that the board runs Firmata")

    def identify(self, timeout_s: float = 1.0) -> str | None:
        """The firmware's name: from the board's greeting, or asked for if that was missed
        (a board that was not reset by the opening, or a greeting lost to the port's flush)."""
        self.sync(timeout_s)
        if not self.board.firmware:
            self.write("arduino", lambda: self.board.sp.write(
                bytes([fc.START_SYSEX, fc.REPORT_FIRMWARE, fc.END_SYSEX])))
            self.sync(timeout_s)
        return self.board.firmware

    def on_stepper_reply(self, fn: Callable[[list[int]], None]) -> None:
        self._stepper_listeners.append(fn)

    def alive(self) -> bool:
        """The port is open, not hung up, pyfirmata2's reader still runs, and the board's
        watchdog has not taken the rig out of this computer's hands."""
        return self.problem() is None

    def problem(self) -> tuple[str, str] | None:
        """Why the link cannot be used, as (what happened, what to check), or None."""
        if self.tripped is not None:
            return (f"the board's host-loss watchdog stopped the pump and turned its PWM "
                    f"outputs off (\"{self.tripped}\")",
                    "what kept this computer from writing to the board for that long (a hung "
                    "or suspended process); reconnect to go on")
        sp = getattr(self.board, "sp", None)
        thread = getattr(self.board, "samplerThread", None)
        if not (sp is not None and sp.is_open and not self.closed
                and thread is not None and thread.is_alive() and not _hung_up(sp)):
            return ("the serial link was lost",
                    "the USB cable and the board's power, then reconnect")
        return None

    def ensure(self, instrument: str, during: str = "") -> None:
        """InstrumentError for ``instrument`` if the link cannot be used (:meth:`problem`)."""
        problem = self.problem()
        if problem is not None:
            what, check = problem
            raise InstrumentError(instrument, f"{what} {during}".strip(), check)

    def sysex(self, instrument: str, cmd: int, body: list[int]) -> None:
        self.write(instrument, lambda: self.board.send_sysex(cmd, body))

    def write(self, instrument: str, fn: Callable[[], None]) -> None:
        self.ensure(instrument)
        try:
            with self._lock:
                fn()
                self._last_write = time.monotonic()
        except self._serial_errors as e:
            raise InstrumentError(instrument, f"serial write failed ({e})",
                                  "the USB cable and the board's power, then reconnect") from None

    def close(self) -> None:
        if self.closed:
            return
        self._stop.set()
        if self.watchdog_s and self.tripped is None:
            # a deliberate close: the board is not to take the silence that follows for a crash
            with contextlib.suppress(InstrumentError):
                self.write("arduino", lambda: self.board.send_sysex(fc.WATCHDOG,
                                                                    fc.watchdog_arm(0)))
        self.closed = True
        try:
            with self._lock:
                self.board.exit()
        except self._serial_errors:
            with contextlib.suppress(*self._serial_errors):
                self.board.samplingOff()
                self.board.sp.close()
        # pyfirmata2's __del__ calls exit() again, which writes to the closed port
        self.board.exit = lambda: None
