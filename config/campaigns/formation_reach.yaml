# Formation control (dissertation ch. 6): reach rate of the pentagon (formation set 6.63) within
# 40 s from random starts at 2.5 m/s, CUF against the reference (flocking) law alone, on the
# same starts and noise.  20 runs give a binomial SE <= 0.11 on each rate; the smoother makes
# a run cost seconds, so chunks are small.
title: formation reach rate, CUF vs reference law
scenario: formation
laws: [reference, cuf]
runs: 20
chunk_runs: 5
duration: 40.0
seed: 1
parameters:
  shape: pentagon
  size: 5.0
  speed: 2.5
