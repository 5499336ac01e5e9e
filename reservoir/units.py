"""Units of the domain: SI throughout (m, s, Pa), with the paper's units as factors.

Time is in seconds with Julian years (365.25 d), the model epoch 1 January 1963
(:mod:`reservoir.production`).
"""
SECONDS_PER_YEAR = 365.25 * 86400.0  # Julian year
SECONDS_PER_DAY = 86400.0
SECONDS_PER_HOUR = 3600.0
MPA = 1e6  # Pa
KM = 1e3  # m
