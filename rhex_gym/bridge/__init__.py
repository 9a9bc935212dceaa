"""The bridge between the env and the classifier: the only code that imports both.

Marker tables built by simulation (``marker_tables``), a table's entries for a clock it
lacks (``clock_entries``), calibration walks of a new robot (``calibration``), walks with
labels and the env's walks as joint logs (``walks``, ``walk_logs``, ``run_logs``), the RL
study's observation arms (``arms``) and the ``rhex-gym`` command (``cli``). The env
(``rhex_gym`` outside this folder) never imports ``wrappers``, and the classifier's core
(``wrappers.core``, ``wrappers.logs``) never imports ``rhex_gym`` (``tests/test_layers.py``).
"""
