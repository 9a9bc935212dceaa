"""The physics: one stride of the robot on its track, in pymunk.

The laws (``dynamics``, ``motor``), the readable reference substep loop
(``reference_loop``, the tests' oracle), the compiled stride kernel (``_stride.c``, loaded by
``kernel``), the stride simulation that drives either (``stride_sim``, ``sim``), the track
as arrays for the kernel (``track_arrays``) and the gait library's admission test
(``gait_admission``). Built on ``world``; imports neither the env nor ``wrappers``.
"""
