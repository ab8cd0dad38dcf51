"""The bench's scene catalogue: every scene spec the suites and the CLI accept.

The simulator knows its built-in scenes and TOML files
(:func:`nlosloc.sim.scene.load_scene`); the bench adds its generated rooms
(``rooms:K[@SEED]``, :mod:`nlosloc.bench.rooms`). Resolving names here, above
both, keeps the simulator free of the bench.
"""

from __future__ import annotations

from pathlib import Path

from nlosloc.sim.scene import Scene, load_scene


def resolve_scene(spec: str | Path) -> Scene:
    """The scene a spec names: ``rooms:K[@SEED]``, a built-in ``NAME[:K]`` or a TOML file.

    Parameters
    ----------
    spec : str or Path

    Returns
    -------
    Scene

    Raises
    ------
    nlosloc.errors.SceneError
        The spec names no scene, or the scene is malformed (one line naming it).
    """
    text = str(spec)
    if text.startswith("rooms:") and not Path(text).exists():
        from nlosloc.bench.rooms import room_from_spec

        return room_from_spec(text)
    return load_scene(spec)
