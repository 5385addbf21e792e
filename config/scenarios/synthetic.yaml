# synthetic: the embedded default; needs no weather files.
description: 40 days from 2014-02-09, embedded synthetic Dutch weather (seed 0)
weather: synthetic
start: '2014-02-09'
days: 40
seed: 0
