"""Melodies as sequences of symbols: built-ins, note text and monophonic MIDI files."""

from __future__ import annotations

import re
from pathlib import Path

from ...errors import untrusted
from .solver import DesignError

_NOTE = re.compile(r"^([A-Ga-g])([#b]?)(-?\d+)$")
_PITCH = {"C": 0, "D": 2, "E": 4, "F": 5, "G": 7, "A": 9, "B": 11}
_NAMES = ["C", "C#", "D", "D#", "E", "F", "F#", "G", "G#", "A", "A#", "B"]

# Ode to Joy (Beethoven, Symphony No. 9, finale), the 62-note theme of S8 in G major.
# Unmarked letters are the octave the paper's keyboard uses: G4 A4 B4 C5 D5; D4 is explicit.
_ODE_PHRASES = [
    "B B C D D C B A G G A B B A A",
    "B B C D D C B A G G A B A G G",
    "A A B G A B C B G A B C B A G A D4",
    "B B C D D C B A G G A B A G G",
]
_ODE_OCTAVE = {"G": "G4", "A": "A4", "B": "B4", "C": "C5", "D": "D5"}

BUILTIN = {
    "ode-to-joy": [
        _ODE_OCTAVE.get(x, x) for phrase in _ODE_PHRASES for x in phrase.split()
    ],
}


def midi_number(name: str) -> int | None:
    """MIDI number of a note name such as ``C#5`` or ``Bb3`` (C4 = 60), else None."""
    m = _NOTE.match(name)
    if not m:
        return None
    letter, acc, octave = m.groups()
    n = _PITCH[letter.upper()] + {"": 0, "#": 1, "b": -1}[acc] + 12 * (int(octave) + 1)
    return n


def note_name(number: int) -> str:
    return f"{_NAMES[number % 12]}{number // 12 - 1}"


def builtin(name: str) -> list[str]:
    try:
        return list(BUILTIN[name])
    except KeyError:
        known = ", ".join(sorted(BUILTIN))
        raise DesignError(f"unknown melody {name!r}; built-in melodies: {known}") from None


def parse_notes(text: str) -> list[str]:
    """Whitespace- or comma-separated symbols; any token is a symbol (note names or not)."""
    tokens = [t for t in re.split(r"[\s,]+", text.strip()) if t]
    if not tokens:
        raise DesignError("no notes given: pass symbols separated by spaces, e.g. \"B4 B4 C5\"")
    return tokens


def sort_alphabet(alphabet: list) -> list:
    """Pitch order when every symbol is a note name, else the order given."""
    nums = [midi_number(str(s)) for s in alphabet]
    if all(n is not None for n in nums):
        return [s for _, s in sorted(zip(nums, alphabet), key=lambda t: t[0])]
    return list(alphabet)


MAX_MIDI_BYTES = 16 * 1024 * 1024


def _open_midi(path: Path):
    import mido

    try:
        if path.stat().st_size > MAX_MIDI_BYTES:
            raise DesignError(f"{path}: larger than {MAX_MIDI_BYTES >> 20} MB: not a melody")
        mid = mido.MidiFile(path)
    except FileNotFoundError:
        raise DesignError(f"MIDI file not found: {path}") from None
    except IsADirectoryError:
        raise DesignError(f"{path}: is a folder, not a MIDI file") from None
    except (OSError, EOFError, ValueError, KeyError, IndexError) as e:
        why = str(e) or ("it ends early" if isinstance(e, EOFError) else type(e).__name__)
        raise DesignError(f"cannot read MIDI file {path}: {why}") from None
    if mid.type == 2:
        raise DesignError(f"{path}: a type 2 MIDI file (independent patterns) has no single "
                          "melody; export it as type 0 or 1")
    tpb = mid.ticks_per_beat or 480
    if not 0 < tpb < 1 << 15:
        raise DesignError(f"{path.name}: {tpb} ticks per beat (SMPTE time code is not read; "
                          "export with metrical timing)")
    return mid, tpb


def _timeline(mid) -> list[tuple[int, int, object]]:
    """Every message of every track as (tick, track, message), in time order (ties in the
    order of the tracks, as mido.merge_tracks has them)."""
    out = []
    for k, track in enumerate(mid.tracks):
        tick = 0
        for msg in track:
            tick += msg.time
            out.append((tick, k, msg))
    out.sort(key=lambda x: x[0])
    return out


def midi_voices(path: str | Path) -> list[dict]:
    """The voices of a MIDI file: one per track and channel that has notes, as ``{"track"
    (0 = the file's first track), "name" (the track's name), "channel" (1-16, as sequencers
    number them), "notes", "chords" (whether its notes overlap: not a melody)}``."""
    mid, _ = _open_midi(Path(path))
    voices: dict[tuple[int, int], dict] = {}
    sounding: dict[tuple[int, int], int] = {}
    names = {k: next((m.name for m in tr if m.type == "track_name"), "")
             for k, tr in enumerate(mid.tracks)}
    for _, k, msg in _timeline(mid):
        if msg.type == "note_on" and msg.velocity > 0:
            v = voices.setdefault((k, msg.channel), {"track": k, "name": names[k],
                                                     "channel": msg.channel + 1, "notes": 0,
                                                     "chords": False})
            v["notes"] += 1
            if sounding.get((k, msg.channel)):
                v["chords"] = True
            sounding[(k, msg.channel)] = sounding.get((k, msg.channel), 0) + 1
        elif msg.type == "note_off" or (msg.type == "note_on" and msg.velocity == 0):
            if sounding.get((k, msg.channel)):
                sounding[(k, msg.channel)] -= 1
    return [voices[key] for key in sorted(voices)]


def describe_voices(voices: list[dict]) -> str:
    """``track 1 "Right hand" channel 1: 120 notes, one at a time; ...``"""
    return "; ".join(f"track {v['track']}" + (f" {v['name']!r}" if v["name"] else "")
                     + f" channel {v['channel']}: {v['notes']} notes, "
                     + ("chords" if v["chords"] else "one at a time") for v in voices)


@untrusted("MIDI file")
def read_midi(path: str | Path, *, track: int | None = None,
              channel: int | None = None) -> list[str]:
    """Note-on order of a monophonic MIDI melody, as note names.

    ``track`` (0 = the file's first) and ``channel`` (1-16) pick one voice of a file with
    several (the melody of a piano score, say); tempo and time signature are read from every
    track. Raises DesignError for an unreadable file, a voice that does not exist, a file
    without notes, or overlapping notes (naming the bar, beat and time of the first overlap,
    and, where the file has several voices, each of them to pick from).
    """
    import mido

    path = Path(path)
    mid, tpb = _open_midi(path)
    if track is not None and not 0 <= track < len(mid.tracks):
        raise DesignError(f"{path.name}: no track {track}: the file has tracks 0-"
                          f"{len(mid.tracks) - 1} ({describe_voices(midi_voices(path))})")
    if channel is not None and not 1 <= channel <= 16:
        raise DesignError(f"channel {channel}: MIDI channels are 1-16")
    tempo = 500_000  # us per beat, the MIDI default
    numerator, denominator = 4, 4
    bar_start_tick, bar_index, bar_len = 0, 1, 4 * tpb
    ticks = 0
    seconds = 0.0
    sounding: dict[tuple[int, int], tuple[float, int]] = {}
    notes: list[str] = []
    for tick, k, msg in _timeline(mid):
        if tick > ticks:
            seconds += mido.tick2second(tick - ticks, tpb, tempo)
            ticks = tick
        if ticks >= bar_start_tick + bar_len:  # whole bars passed, counted at once
            passed = (ticks - bar_start_tick) // bar_len
            bar_start_tick += passed * bar_len
            bar_index += passed
        if msg.type == "set_tempo":
            tempo = msg.tempo
        elif msg.type == "time_signature":
            numerator, denominator = msg.numerator, msg.denominator
            bar_len = int(numerator * tpb * 4 / denominator)
            if bar_len < 1:
                raise DesignError(f"{path.name}: the time signature {numerator}/{denominator} "
                                  f"at {tpb} ticks per beat gives bars of no length")
        elif not msg.type.startswith("note") or (
                (track is not None and k != track)
                or (channel is not None and msg.channel != channel - 1)):
            continue
        elif msg.type == "note_on" and msg.velocity > 0:
            if sounding:
                (ch, other), _ = next(iter(sounding.items()))
                beat = (ticks - bar_start_tick) / (tpb * 4 / denominator) + 1
                voices = [v for v in midi_voices(path)
                          if (track is None or v["track"] == track)
                          and (channel is None or v["channel"] == channel)]
                pick = (f"; the file has {len(voices)} voices ({describe_voices(voices)}): "
                        "pick a melody with --track N and --channel N" if len(voices) > 1
                        else "")
                raise DesignError(
                    f"{path.name}: polyphonic at bar {bar_index}, beat {beat:.2f} "
                    f"(t = {seconds:.3f} s): {note_name(msg.note)} starts while "
                    f"{note_name(other)} still sounds; the designer needs one note at a time"
                    + pick)
            sounding[(msg.channel, msg.note)] = (seconds, ticks)
            notes.append(note_name(msg.note))
        elif msg.type == "note_off" or (msg.type == "note_on" and msg.velocity == 0):
            sounding.pop((msg.channel, msg.note), None)
    if not notes:
        voice = "".join([f" on track {track}" if track is not None else "",
                         f" on channel {channel}" if channel is not None else ""])
        raise DesignError(f"{path.name}: the MIDI file contains no notes{voice}"
                          + (f" ({describe_voices(midi_voices(path))})" if voice else ""))
    return notes


def write_midi(path: str | Path, notes: list[str], *, beat_ticks: int = 480, gap: int = 0) -> None:
    """Write ``notes`` as a monophonic MIDI file, one beat each (for tests and examples)."""
    import mido

    mid = mido.MidiFile(ticks_per_beat=beat_ticks)
    track = mido.MidiTrack()
    mid.tracks.append(track)
    for name in notes:
        n = midi_number(name)
        if n is None:
            raise DesignError(f"{name!r} is not a note name (e.g. C#5)")
        track.append(mido.Message("note_on", note=n, velocity=64, time=gap))
        track.append(mido.Message("note_off", note=n, velocity=0, time=beat_ticks - gap))
    mid.save(path)


def write_performance(path: str | Path, keys: list[dict], *, tempo_us: int = 500_000,
                      beat_ticks: int = 480) -> int:
    """A recorded performance as a MIDI file to listen to: each key press a note on, its
    release the note off, at the times recorded (``keys``: {"t_s", "note", "edge"} in time
    order; ``edge`` "press" or "release"). Returns the notes written."""
    import mido

    mid = mido.MidiFile(ticks_per_beat=beat_ticks)
    track = mido.MidiTrack()
    mid.tracks.append(track)
    track.append(mido.MetaMessage("set_tempo", tempo=tempo_us, time=0))
    events = sorted((k for k in keys if midi_number(k["note"]) is not None),
                    key=lambda k: k["t_s"])
    t0 = events[0]["t_s"] if events else 0.0
    tick = 0
    down: set = set()
    written = 0
    for k in events:
        at = int(round(mido.second2tick(k["t_s"] - t0, beat_ticks, tempo_us)))
        n = midi_number(k["note"])
        if k["edge"] == "press":
            track.append(mido.Message("note_on", note=n, velocity=80, time=max(0, at - tick)))
            down.add(n)
            written += 1
        elif n in down:
            track.append(mido.Message("note_off", note=n, velocity=0, time=max(0, at - tick)))
            down.discard(n)
        else:
            continue
        tick = max(tick, at)
    for n in sorted(down):  # still sounding at the end: let them ring one beat
        track.append(mido.Message("note_off", note=n, velocity=0, time=beat_ticks))
        beat_ticks = 0
    mid.save(path)
    return written
