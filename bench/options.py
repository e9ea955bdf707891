"""``--name=value`` options of ``python -m bench NAME ...`` (each bench reads only the names it knows)."""


def option(argv: list[str], name: str, default: str | None) -> str | None:
    """The value of the last ``--name=value`` in ``argv``, else ``default``."""
    value = default
    for a in argv:
        if a.startswith(f"--{name}="):
            value = a.split("=", 1)[1]
    return value
