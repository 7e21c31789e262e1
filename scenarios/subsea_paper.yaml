# The subsea compression case by the method as the paper states it: Eq. (18) degradation
# H -> D1 -> D2 over cycles 51-100 and 151-200, reservoir pressure switching 11/12 MPa every
# 50 cycles, noise 0.5 % of the value, 220 cycles ending at the scheduled maintenance, and a
# belief that is a proper filter: a left-to-right Markov chain H -> D1 -> D2 (docs/method.md).
name: subsea_paper
description: Subsea gas compression, degrading compressor H -> D1 -> D2, paper method
case: subsea
method: paper
algorithm: jsdr
seed: 1
