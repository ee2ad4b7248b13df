"""The ``physics=``/``drone=`` map keys set on a spec (what ``--physics``/``--drone`` do).

Every map-loading command takes both options (:mod:`dronerange.cli_options`) and passes
its ``--map`` through :func:`spec_with_physics`, so a command line and a map spec name
the same world (and the same sweep job key).
"""

from __future__ import annotations


def spec_with_physics(spec: str, physics: str | None = None, drone: str | None = None
                      ) -> str:
    """``spec`` with its ``physics=``/``drone=`` keys set (``None`` leaves a key as it is).

    >>> spec_with_physics("random:n=50,physics=paper", "liu", "m100")
    'random:n=50,physics=liu,drone=m100'
    >>> spec_with_physics("grid:n=4")
    'grid:n=4'
    """
    if physics is None and drone is None:
        return spec
    kind, _, rest = spec.strip().partition(":")
    items = [item for item in rest.split(",") if item.strip()]
    for key, value in (("physics", physics), ("drone", drone)):
        if value is not None:
            items = [item for item in items if item.strip().partition("=")[0].strip() != key]
            items.append(f"{key}={value}")
    return kind + ":" + ",".join(items)
