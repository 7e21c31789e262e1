# The CSTR case study by the method as the paper states it, with the original code's errors
# fixed (docs/method.md lists every decision and its default).
name: cstr_paper
description: CSTR, 9 rival kinetic models, paper method (corrected JSDR, Eq. 7 total modifier)
case: cstr
method: paper
algorithm: jsdr
seed: 1
