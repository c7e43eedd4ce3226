#!/usr/bin/env bash
# Build the snapbench firmware (snapbench/snapbench.ino) for an Arduino Uno with plain avr-gcc
# and Debian's Arduino core, no Arduino IDE:
#
#   apt-get install gcc-avr avr-libc arduino-core-avr
#   instruments/firmware/build.sh [--library DIR|TARBALL] [--out DIR]
#
# --library  ConfigurableFirmata 3.4: a folder (e.g. ~/Arduino/libraries/ConfigurableFirmata,
#            from the Arduino library index or https://github.com/firmata/ConfigurableFirmata)
#            or a tarball of one; default $CONFIGURABLE_FIRMATA, else the copy in
#            ../shared/firmware beside the repository, else ~/Arduino/libraries.
# --out      where snapbench.elf and snapbench.hex go (default build/firmware in the repo).
# Flash the hex with the avrdude line in docs/instruments.md.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
library="${CONFIGURABLE_FIRMATA:-}"
out="$repo/build/firmware"
while [ $# -gt 0 ]; do
  case "$1" in
    --library) library="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    -h|--help) sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "build.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
if [ -z "$library" ]; then
  for cand in "$repo"/../shared/firmware/ConfigurableFirmata-*.tar.gz \
              "$HOME/Arduino/libraries/ConfigurableFirmata"; do
    if [ -e "$cand" ]; then library="$cand"; break; fi
  done
fi
if [ -z "$library" ] || [ ! -e "$library" ]; then
  echo "build.sh: ConfigurableFirmata not found; give --library DIR (Arduino library index:" \
       "ConfigurableFirmata 3.4)" >&2
  exit 2
fi
core=/usr/share/arduino/hardware/arduino/avr
for tool in avr-gcc avr-g++ avr-objcopy avr-size; do
  command -v "$tool" >/dev/null || { echo "build.sh: $tool missing: apt-get install gcc-avr avr-libc" >&2; exit 2; }
done
[ -d "$core/cores/arduino" ] || { echo "build.sh: no Arduino core in $core: apt-get install arduino-core-avr" >&2; exit 2; }

mkdir -p "$out"
obj="$out/obj"
rm -rf "$obj"
mkdir -p "$obj"
if [ -f "$library" ]; then
  mkdir -p "$obj/lib"
  tar xzf "$library" -C "$obj/lib"
  lib="$(dirname "$(find "$obj/lib" -name ConfigurableFirmata.h -path '*/src/*' | head -1)")"
else
  lib="$library/src"
fi
[ -f "$lib/ConfigurableFirmata.h" ] || { echo "build.sh: $library holds no src/ConfigurableFirmata.h" >&2; exit 2; }

mcu=(-mmcu=atmega328p -DF_CPU=16000000L -DARDUINO=10807 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR)
# WString.cpp needs DECIMAL_DIG, which avr-libc 2.0's float.h leaves out
common=("${mcu[@]}" -Os -g -ffunction-sections -fdata-sections -flto -DDECIMAL_DIG=__DECIMAL_DIG__
        -I"$core/cores/arduino" -I"$core/variants/standard" -I"$lib" -I"$here/snapbench")
cxx=(-std=gnu++11 -fpermissive -fno-exceptions -fno-threadsafe-statics -Wno-error=narrowing)

sources=("$core"/cores/arduino/*.c "$core"/cores/arduino/*.cpp "$core"/cores/arduino/*.S)
for f in ConfigurableFirmata FirmataExt FirmataFeature FirmataReporting DigitalInputFirmata \
         DigitalOutputFirmata AnalogInputFirmata AnalogOutputFirmata AccelStepperFirmata \
         utility/AccelStepper utility/MultiStepper; do
  sources+=("$lib/$f.cpp")
done
objects=()
for src in "${sources[@]}"; do
  o="$obj/$(echo "${src#/}" | tr '/' '_').o"
  case "$src" in
    *.c) avr-gcc "${common[@]}" -std=gnu11 -c "$src" -o "$o" ;;
    *.S) avr-gcc "${common[@]}" -x assembler-with-cpp -c "$src" -o "$o" ;;
    *) avr-g++ "${common[@]}" "${cxx[@]}" -c "$src" -o "$o" ;;
  esac
  objects+=("$o")
done
avr-g++ "${common[@]}" "${cxx[@]}" -x c++ -include Arduino.h -c "$here/snapbench/snapbench.ino" \
  -o "$obj/snapbench.o"
avr-gcc "${mcu[@]}" -Os -flto -fuse-linker-plugin -Wl,--gc-sections -o "$out/snapbench.elf" \
  "$obj/snapbench.o" "${objects[@]}" -lm
avr-objcopy -O ihex -R .eeprom "$out/snapbench.elf" "$out/snapbench.hex"
avr-size --mcu=atmega328p -C "$out/snapbench.elf" | grep -E "Program|Data" >&2
echo "$out/snapbench.hex"
