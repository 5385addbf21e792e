# paper-week: the paper's scale (SPEC §6): one winter week of a young crop on the WUR
# glasshouse weather of 2014, about 11 g m-2 of dry matter at the end.
description: 7 days from 2014-01-10, WUR glasshouse weather 2014 (the paper's scale)
weather: ../shared/weather/WurGlas2014/outdoorWeatherWurGlas2014.csv
start: '2014-01-10'
days: 7
