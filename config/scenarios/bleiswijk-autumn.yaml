# bleiswijk-autumn: weather no shipped model was trained or tuned on. The models' data leave
# out 2009 (KNMI 2008, 2010-2012 and synthetic years), and no setting was measured on it.
description: 40 days from 2009-10-20, Bleiswijk weather 2009 (unseen by every model)
weather: ../shared/weather/Bleiswijk/GL2009.csv
start: '2009-10-20'
days: 40
