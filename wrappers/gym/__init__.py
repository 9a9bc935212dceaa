"""The classifier as Gymnasium and Stable-Baselines3 wrappers.

``TerrainLabelObservation`` (``observation``) and its vector form
(``vector_observation``), the stacked-history arm (``vector_history``) and the SB3 adapter of
a native vector env (``sb3_vec_env``). They use the classifier's core; for a clock the table
lacks they ask the bridge (``rhex_gym.bridge.clock_entries``) to simulate its entries.
"""
