# paper-scale: the paper's training data at its scale (20 years of MPC closed loops at 15 min,
# SPEC §4), plus what the neural MPC needs beyond it (README, "Paper-scale data").
#   greenhouse-ros dataset --plan paper-scale --out data/paper-scale [--executor ray]
# Weather paths are taken from the working directory, as in the scenario files.
description: >-
  20 years of 40-day crop cycles (Schiphol KNMI 2008, 2010-2012 and synthetic years 1-16),
  each as a van Henten MPC closed loop and an excitation episode, with 300 step-response
  branches per episode. KNMI 2009 stays out so that bleiswijk-autumn (GL2009) remains weather
  no model saw.
weather:
  - ../shared/weather/Amsterdam/KNMI2008.csv
  - ../shared/weather/Amsterdam/KNMI2010.csv
  - ../shared/weather/Amsterdam/KNMI2011.csv
  - ../shared/weather/Amsterdam/KNMI2012.csv
  - synthetic:1
  - synthetic:2
  - synthetic:3
  - synthetic:4
  - synthetic:5
  - synthetic:6
  - synthetic:7
  - synthetic:8
  - synthetic:9
  - synthetic:10
  - synthetic:11
  - synthetic:12
  - synthetic:13
  - synthetic:14
  - synthetic:15
  - synthetic:16
days: 40
seed: 0
excitation: 1
step_responses: 300
step_horizon: 24
