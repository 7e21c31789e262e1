# A long subsea run in which maintenance replaces the compressor: 10 cycles after each shutdown
# (or at the scheduled plant age of 220) the unit is new, the degradation schedule restarts and
# the belief and modifiers reset; the run shows repeated degrade -> identify -> repair cycles.
name: subsea_repairs
description: Subsea compression over 660 cycles with compressor replacements after each shutdown
case: subsea
method: paper
algorithm: ecm
seed: 1
cycles: 660
maintenance:
  cycle: 220
  replace_and_continue: true
  after_shutdown: 10
