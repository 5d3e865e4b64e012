"""From a mission and a key to a timed path: the paper's method and what is built on it.

The core, pure and free of I/O: ``awg`` (eq. 3-7), ``planner`` (Sec. 4), ``safety``
(obstacles, boundary), ``metrics`` (Sec. 5.1). Their entropy source, ``protean_mav.chaos``
(the cat map of eq. 1, the keyed source), sits one level up, beside ``errors``: the FTO
baseline in ``sim`` draws from the cat map too, and ``sim`` sits below ``planning`` (the
kinematic schedule is flown with it).

Around it: ``parameters`` (resolution before planning), ``plan_mission`` (a GeoMission
planned, alpha selected, fresh keys drawn until one fits), ``planned`` (the result and its
mission items), ``schedule`` (the kinematic timetable), ``key`` (patrol.key) and
``key_binding`` (one key, one mission), ``replay`` (where the vehicle is at time t),
``timekeeper`` (the speed that keeps the timetable), ``track_vs_plan`` (a flown track
against the plan), ``outputs`` (the mission files, the ``--json`` summary) and
``capacity`` (fewer laps to fit the autopilot).
"""
