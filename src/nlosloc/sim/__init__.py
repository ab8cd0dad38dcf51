"""The simulator: sessions in ``nlosloc-session/1`` made from physics.

World geometry, scenes, propagation (image sources, BTM edge diffraction,
rendering) and sensor models.

Apart from the estimator: it imports the session writer (:mod:`nlosloc.io`) and nothing
else of it; the estimator may use its pure kernels :mod:`nlosloc.sim.geometry` and
:mod:`nlosloc.sim.propagation.btm` (the physics model predicts with BTM), nothing more
(enforced by ``lint-imports``, see ``pyproject.toml``).
"""
