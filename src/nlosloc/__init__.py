"""nlosloc: find a sound source around the corner.

Diffraction- and reflection-aware robot audition, fused with an RGB-D camera's
detections in a grid recursive Bayesian estimator.

The public API (imported on first use, so that ``import nlosloc`` stays light)::

    import nlosloc

    session = nlosloc.read_session("sessions/chamber4")     # nlosloc-session/1
    result = nlosloc.localize(session, nlosloc.LocalizeConfig(method="physics"))

    # or item by item, as a live rig would feed it
    loc = nlosloc.Localizer(session)
    for item in nlosloc.sensor_items(session, nlosloc.observe_session(session)):
        estimate = loc.step(item)                            # a camera frame or a sound event

    # a session from physics
    sim = nlosloc.simulate(nlosloc.load_scene("chamber:4"))

See ``docs/api.md``.
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("nlosloc")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

# public name -> module that defines it
_API = {
    "read_session": "nlosloc.io",
    "write_session": "nlosloc.io",
    "Session": "nlosloc.io",
    "Scan": "nlosloc.io",
    "ReadLimits": "nlosloc.io",
    "load_scene": "nlosloc.sim.scene",
    "Scene": "nlosloc.sim.scene",
    "simulate": "nlosloc.sim.simulate",
    "Simulation": "nlosloc.sim.simulate",
    "observe_session": "nlosloc.observe",
    "EventObservation": "nlosloc.observe",
    "ObserveConfig": "nlosloc.observe",
    "LocalizeConfig": "nlosloc.localizer",
    "Localizer": "nlosloc.localizer",
    "localize": "nlosloc.localizer",
    "sensor_items": "nlosloc.localizer",
    "LocalizeResult": "nlosloc.localizer",
    "EventResult": "nlosloc.localizer",
    "AuditoryModel": "nlosloc.likelihood.models",
    "read_result": "nlosloc.evaluate",
    "errors_against_truth": "nlosloc.evaluate",
    "NlosError": "nlosloc.errors",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    """The public names, each imported from its module on first use (PEP 562)."""
    if name in _API:
        value = getattr(import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'nlosloc' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
