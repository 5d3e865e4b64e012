"""Adversaries who watch the vehicle and aim at it (pure library, no I/O).

- ``shots``: the observer (rate, noise, history), the shooter (aim time, flight time, hit
  radius), targets (timed paths) and the 99 % Wilson interval;
- ``predictors``: constant velocity, CTRV, Kalman, "knows the route", "knows the method";
- ``recovery``: the state-recovery attack on the cat-map source and the next-waypoint
  experiment against the uniform-guess rate;
- ``assess``: the targets of a mission and the Monte-Carlo tasks; ``report``: the whole
  assessment as a dict, a text table and a plot. docs/adversary.md says what they measure.
"""
