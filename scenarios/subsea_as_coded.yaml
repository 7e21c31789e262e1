# The subsea compression case exactly as the original code ran its baseline: the as-run
# degradation schedule (blend factors (k-30)/30 and (k-90)/30), square-wave reservoir pressure,
# additive noise on the scaled states, the belief skip rule and floor, 250 cycles.
# With the recorded noise it reproduces reference/runs/subsea_baseline.json (shutdown at 160).
# The paper's other recorded runs are expressed by overriding fields, e.g. the ECM run:
#   noise: {sigma: 0.005}, filters: {k_eps: 1, k_lambda: 1, k_u: 0.25}, algorithm: ecm
# and the fixed-alpha JSDR runs, which have their own recorded noise (alpha = 0.95 reproduces
# reference/runs/subsea_jsdr_alpha095.json):
#   idopt run scenarios/subsea_as_coded.yaml --algorithm jsdr --set jsdr.alpha=0.95 \
#     --noise ../shared/reference/noise/subsea_jsdr_recorded.json
name: subsea_as_coded
description: Subsea gas compression, degrading compressor H -> D1 -> D2, as the original code ran it
case: subsea
method: as_coded
algorithm: baseline
noise:
  sigma: 0.01
  recorded: reference:noise/subsea_recorded.json
