"""The dynamic-coupling classifier (Komsuoglu 2010, Sections II, IV, V), pure numpy.

Stride markers (``markers``, Eq. 8), the Poincare steady-state test (``poincare``, Eq. 3),
marker tables (``table``), matchers (``matchers``, Eq. 9 and learned), the per-stride
classifier (``classifier``) and its batched features (``features``), and table coverage
(``coverage``). Nothing here imports ``rhex_gym``, pymunk or Gymnasium.
"""
