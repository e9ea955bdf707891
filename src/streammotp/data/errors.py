"""The one exception type of the data stage: bad input, with the file, field or token in the message."""

from streammotp.cli_errors import InputError


class DataError(InputError, ValueError):
    """Input data (dataroot tables, splits, detection JSON, config) is malformed or inconsistent."""
