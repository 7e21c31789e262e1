# The CSTR case study exactly as the original code ran it (spec cstr.md), quirks included:
# impurity from the true plant C_D, squared total modifier, JSDR sign errors and pairwise-KL
# divergence scaled by 1e-4, alpha = argmax of the optimal value over 10 random strata.
# With the recorded noise it reproduces reference/runs/cstr_{baseline,ecm}.json.
name: cstr_as_coded
description: CSTR, 9 rival kinetic models, as the original code ran it
case: cstr
method: as_coded
algorithm: baseline
noise:
  sigma: 0.02
  recorded: reference:noise/cstr_recorded.json
