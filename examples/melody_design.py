"""Design the actuators for a melody typed as notes (S7, S8) and check them in the hysteron
model before anything is moulded.

    python examples/melody_design.py ["E4 E4 F4 G4 G4 F4 E4 D4"]
"""

import sys

import snapbench as sb

notes = sys.argv[1] if len(sys.argv) > 1 else "B4 B4 C5 D5 D5 C5 B4 A4 G4 G4 A4 B4 B4 A4 A4"
design = sb.design_actuators(notes, material="pdms")
print("s_max", " < ".join(design["s_max"]), "| s_min", " < ".join(design["s_min"]))
for a in design["actuators"]:
    print(f"{a.name:4} p_max {a.p_max_kpa:6.2f} kPa  p_min {a.p_min_kpa:5.2f} kPa  "
          f"theta_s {a.theta_deg:5.2f} deg  t_s/r_o {a.ts_over_ro:.4f}")
heard = sb.play(notes, design["actuators"])
wanted = notes.split()
print("plays:", " ".join(heard))
assert heard[-len(wanted):] == wanted, "the design does not play the melody"
print(f"the melody's {len(wanted)} notes play after {len(heard) - len(wanted)} of preparation")
