# synthetic-40: the README's main job, its own 40 days (the embedded default weather).
description: 40 days from 2014-02-09, embedded synthetic Dutch weather (seed 0), the main job's
weather: synthetic
start: '2014-02-09'
days: 40
seed: 0
