"""The world the robot runs in: its parameters, its clocks, its sensors and the ground.

Plain data and pure functions, no simulation: the robot and simulation parameters
(``params``), the Buehler clock and the gait library (``gait``, ``gaits``), the robots that
vary (``variation``), the hip encoders (``sensors``), tracks of ground segments (``track``,
shipped files in ``tracks/``) and the library of named grounds (``grounds``). Nothing here
imports ``physics``, the env or ``wrappers``.
"""
