# season-40: the benchmark of the public van Henten MPC studies.
description: 40 days from 2014-02-09, WUR glasshouse weather 2014 (the benchmark season)
weather: ../shared/weather/WurGlas2014/outdoorWeatherWurGlas2014.csv
start: '2014-02-09'
days: 40
